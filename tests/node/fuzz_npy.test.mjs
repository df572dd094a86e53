// Mutation fuzzing of the Node CLI's .npy reader (www/cli.mjs readNpy, the one .npy parser of
// the project): seeded random edits of valid files (bytes changed, cut, inserted, header text
// swapped) must give { shape, data } consistent with each other or an Error, never another
// exception type, a hang or an allocation larger than the file. JavaScript has no
// coverage-guided fuzzer here, so this is a seeded sweep with a time budget:
// `FUZZ_SECONDS=600 node --test tests/node/fuzz_npy.test.mjs` for a long run (it prints the
// number of inputs tried); `node --test` runs it for 3 s.
import test from 'node:test';
import assert from 'node:assert/strict';
import { readNpy, npyBytes } from '../../www/cli.mjs';

const SECONDS = Number(process.env.FUZZ_SECONDS ?? 3);

// xorshift32: the same inputs on every run.
function rng(seed) {
  let s = seed >>> 0 || 1;
  return (n) => {
    s ^= s << 13;
    s >>>= 0;
    s ^= s >>> 17;
    s ^= s << 5;
    s >>>= 0;
    return s % n;
  };
}

const u8npy = (shape, values) => {
  const f = npyBytes(shape, Float32Array.from(values));
  const text = Buffer.from(f).toString('latin1').replace("'<f4'", "'|u1'");
  const head = text.indexOf('\n') + 1;
  return new Uint8Array(Buffer.concat([Buffer.from(text.slice(0, head), 'latin1'), Buffer.from(values)]));
};

const seeds = [
  npyBytes(
    [4, 3],
    Float32Array.from({ length: 12 }, (_, i) => i / 11),
  ),
  npyBytes([5], Float32Array.of(0, 0.25, 0.5, 0.75, 1)),
  u8npy([2, 4], [0, 9, 80, 255, 1, 2, 3, 4]),
];
const tokens = [
  "'<f4'",
  "'|u1'",
  "'<f8'",
  'True',
  'False',
  '(4, 3)',
  '(0,)',
  '(99999999, 99999999)',
  '(-1, 3)',
  '()',
  "'shape'",
  '{',
  '}',
];

function mutate(bytes, r) {
  let b = Array.from(bytes);
  const n = 1 + r(4);
  for (let k = 0; k < n; k++) {
    const i = r(b.length + 1);
    switch (r(5)) {
      case 0:
        if (b.length) b[i % b.length] = r(256);
        break;
      case 1:
        b = b.slice(0, i);
        break;
      case 2:
        b.splice(i, 0, r(256));
        break;
      case 3:
        b.splice(i, 1 + r(8));
        break;
      default: {
        const t = Buffer.from(b).toString('latin1');
        const from = tokens[r(tokens.length)];
        b = Array.from(Buffer.from(t.replace(from, tokens[r(tokens.length)]), 'latin1'));
      }
    }
  }
  return new Uint8Array(b);
}

test(`readNpy on mutated files for ${SECONDS} s: a consistent array or an Error`, () => {
  const r = rng(20261215);
  const end = Date.now() + SECONDS * 1000;
  let tried = 0;
  let parsed = 0;
  for (const s of seeds)
    assert.equal(
      readNpy(s).data.length,
      readNpy(s).shape.reduce((a, c) => a * c, 1),
    );
  while (Date.now() < end) {
    const input = mutate(seeds[r(seeds.length)], r);
    tried += 1;
    let out;
    try {
      out = readNpy(input);
    } catch (e) {
      assert.ok(
        e instanceof Error && !(e instanceof RangeError) && !(e instanceof TypeError),
        `input #${tried} (${Buffer.from(input).toString('base64')}): ${e?.name}: ${e?.message}`,
      );
      continue;
    }
    parsed += 1;
    const count = out.shape.reduce((a, c) => a * c, 1);
    assert.ok(
      out.shape.every((d) => Number.isInteger(d) && d >= 0),
      `input #${tried}: shape ${out.shape}`,
    );
    assert.equal(out.data.length, count, `input #${tried}: ${out.data.length} values for shape ${out.shape}`);
    assert.ok(out.data.length * 4 <= input.length * 4 + 64, `input #${tried}: more values than bytes`);
  }
  console.log(`readNpy fuzz: ${tried} inputs in ${SECONDS} s, ${parsed} parsed, the rest rejected with an Error`);
  assert.ok(tried > 100 && parsed > 0);
});
