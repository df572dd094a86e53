// The README's JS snippet, run as a reader would run it: its one ```js block, from the
// repository root, as an ES module on stdin (so the README cannot promise an API the package
// does not have). Needs pkg-node/ (`make pkg-node`). The Rust snippet is a doctest (src/lib.rs).
import test from 'node:test';
import assert from 'node:assert/strict';
import { spawnSync } from 'node:child_process';
import { fileURLToPath } from 'node:url';
import fs from 'node:fs';
import path from 'node:path';

const root = path.join(path.dirname(fileURLToPath(import.meta.url)), '..', '..');

function jsBlocks(markdown) {
  return [...markdown.replace(/\r\n/g, '\n').matchAll(/^```js\n([\s\S]*?)^```$/gm)].map((m) => m[1]);
}

test("the README's JS snippet runs on pkg-node and prints the map", () => {
  const blocks = jsBlocks(fs.readFileSync(path.join(root, 'README.md'), 'utf8'));
  assert.equal(blocks.length, 1, 'README.md holds one ```js block');
  const r = spawnSync(process.execPath, ['--input-type=module', '-'], {
    cwd: root,
    input: blocks[0],
    encoding: 'utf8',
    timeout: 300_000,
  });
  assert.equal(r.status, 0, `exit ${r.status} ${r.signal ?? ''}\n${r.stderr}`);
  const m = r.stdout.match(/^600 x 600 cells, (\d+) occupied, (\d+) unknown$/m);
  assert.ok(m, `unexpected output: ${r.stdout}`);
  const [occupied, unknown] = [Number(m[1]), Number(m[2])];
  assert.ok(occupied > 0 && occupied + unknown < 600 * 600, `${occupied} occupied, ${unknown} unknown`);
});
