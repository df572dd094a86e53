// The JS lint gate (`make lint`): ESLint's recommended rules over the demo, the Node CLI, the
// Node and browser tests and the benchmarks, each file with the globals of where it runs.
import js from '@eslint/js';
import globals from 'globals';

export default [
  {
    ignores: ['pkg*/**', 'www/pkg*/**', 'npm/**', 'dist/**', 'node_modules/**', 'target/**', 'tests/e2e/artifacts/**'],
  },
  js.configs.recommended,
  {
    files: ['**/*.js', '**/*.mjs'],
    languageOptions: { ecmaVersion: 2024, sourceType: 'module', globals: globals.node },
  },
  { files: ['www/app.js'], languageOptions: { globals: globals.browser } },
  // The browser tests hand functions to the page (`page.evaluate`), which run there.
  { files: ['tests/e2e/**'], languageOptions: { globals: { ...globals.node, ...globals.browser } } },
  { files: ['www/worker.js'], languageOptions: { globals: globals.worker } },
];
