// Lint of the dashboard's JavaScript (assets/dashboard, ES modules in the
// browser) and of this browser test (Node): eslint's recommended rules.
// Run from the repository root (paths are relative to it):
//   tests/browser/node_modules/.bin/eslint -c tests/browser/eslint.config.js assets/dashboard tests/browser
// (CI: .ci/lint.sh).
import js from "@eslint/js";
import globals from "globals";
import { defineConfig } from "eslint/config";

export default defineConfig([
  {
    files: ["assets/dashboard/**/*.js"],
    extends: [js.configs.recommended],
    languageOptions: {
      ecmaVersion: 2024,
      sourceType: "module",
      globals: globals.browser,
    },
  },
  {
    files: ["tests/browser/*.mjs", "tests/browser/*.js"],
    extends: [js.configs.recommended],
    languageOptions: {
      ecmaVersion: 2024,
      sourceType: "module",
      globals: { ...globals.node, ...globals.browser },
    },
  },
]);
