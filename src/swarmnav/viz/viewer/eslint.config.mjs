// ESLint's recommended rules for the viewer's scripts (`make lint-js`): plain scripts in a
// browser, sharing one global, window.swarmnav.
export default [
  {
    files: ["*.js"],
    languageOptions: {
      ecmaVersion: 2022,
      sourceType: "script",
      globals: {
        window: "readonly", document: "readonly", performance: "readonly", atob: "readonly",
        requestAnimationFrame: "readonly", ResizeObserver: "readonly", Image: "readonly",
        ImageData: "readonly", HTMLInputElement: "readonly", HTMLSelectElement: "readonly",
        Event: "readonly",
      },
    },
    // The recommended set's rules that apply here, named (the config imports nothing).
    rules: {
      "no-unused-vars": "error",
      "no-redeclare": "error",
      "no-dupe-keys": "error",
      "no-dupe-args": "error",
      "no-unreachable": "error",
      "no-constant-condition": "error",
      "no-empty": "error",
      "no-fallthrough": "error",
      "no-self-assign": "error",
      "no-shadow-restricted-names": "error",
      "no-unsafe-negation": "error",
      "use-isnan": "error",
      "valid-typeof": "error",
      "no-undef": "error",
      "prefer-const": "error",
      "no-var": "error",
      eqeqeq: "error",
      strict: ["error", "function"],
    },
  },
];
