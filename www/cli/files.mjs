// The Node CLI's files (`www/cli.mjs`): inputs read only when they are regular files under a
// size cap, outputs written atomically beside their targets (the native CLI's
// `files::write_set_atomic`), and `.npy` read and written. Nothing here knows the model.
import crypto from 'node:crypto';
import fs from 'node:fs';

// Input caps, checked on the file's size before a byte is read: a scan is some MB and the
// library refuses much less than these anyway, but only after the whole file sits in memory
// (a sparse 1.5 GB "scan" cost 3.2 GB).
const MiB = 2 ** 20;
const CAP = {
  scan: { bytes: 64 * MiB, what: 'a scan or label image' },
  weights: { bytes: 256 * MiB, what: 'a weights file' },
  text: { bytes: 64 * MiB, what: 'a JSON or CSV file' },
};

/**
 * The bytes of the regular file `file`, refused unread when it is anything else (a FIFO would
 * hang the run, /dev/zero never ends) or larger than the cap of its `kind` (a key of CAP).
 * A plain Uint8Array, not a Buffer: a Buffer's `slice` is a view, which `readNpy` must not get.
 */
export function readInput(file, kind) {
  const cap = CAP[kind];
  // Non-blocking, so that opening a FIFO returns at once and fstat can refuse it.
  const fd = fs.openSync(file, fs.constants.O_RDONLY | (fs.constants.O_NONBLOCK ?? 0));
  try {
    const st = fs.fstatSync(fd);
    if (!st.isFile()) throw new Error(`${file} is not a regular file (${fileKind(st)})`);
    if (st.size > cap.bytes)
      throw new Error(
        `${file} is ${st.size} bytes (${(st.size / MiB).toFixed(1)} MiB): ${cap.what} may be at most ${cap.bytes / MiB} MiB`,
      );
    const bytes = new Uint8Array(st.size);
    let n = 0;
    for (let got; n < bytes.length && (got = fs.readSync(fd, bytes, n, bytes.length - n, n)) > 0;) n += got;
    return n === bytes.length ? bytes : bytes.subarray(0, n);
  } finally {
    fs.closeSync(fd);
  }
}

/** `readInput` of a JSON or CSV file, as text. */
export function readText(file) {
  const bytes = readInput(file, 'text');
  return Buffer.from(bytes.buffer, bytes.byteOffset, bytes.byteLength).toString('utf8');
}

export function fileKind(st) {
  if (st.isDirectory()) return 'a folder';
  if (st.isSymbolicLink()) return 'a symbolic link';
  if (st.isFIFO()) return 'a FIFO';
  if (st.isSocket()) return 'a socket';
  if (st.isCharacterDevice() || st.isBlockDevice()) return 'a device';
  return 'not a plain file';
}

/**
 * A new temporary beside `file` holding `data`. Its name is random and it is created
 * exclusively ('wx'), so a link planted in --out under a guessable name cannot redirect the
 * write elsewhere.
 */
function writeTemp(file, data) {
  for (let attempt = 0; ; attempt++) {
    const tmp = `${file}.tmp-${crypto.randomBytes(8).toString('hex')}`;
    let fd;
    try {
      fd = fs.openSync(tmp, 'wx', 0o666);
    } catch (e) {
      if (e.code === 'EEXIST' && attempt < 8) continue;
      throw e;
    }
    try {
      fs.writeFileSync(fd, data);
    } catch (e) {
      fs.closeSync(fd);
      fs.rmSync(tmp, { force: true });
      throw e;
    }
    fs.closeSync(fd);
    return tmp;
  }
}

/** Writes `data` to `file` so that a reader never sees half of it. */
export function writeAtomic(file, data) {
  writeFilesAtomic([[file, data]]);
}

/**
 * Writes files (path -> bytes) beside each other as one set: every temporary first, then
 * every target checked, the renames only once all of that has passed, so a failed write or a
 * folder in the way leaves the previous set and no temporaries (Rust's
 * `files::write_set_atomic`). A rename failing after others (a target swapped in between)
 * cannot be undone: the error says which files were already replaced.
 */
export function writeFilesAtomic(files) {
  const temps = [];
  const replaced = [];
  try {
    for (const [file, data] of files) temps.push([writeTemp(file, data), file]);
    // Only a regular file is replaced: renaming over a link, a FIFO or a device would swap
    // out something that is not ours, and a folder would fail only halfway through the set.
    for (const [, file] of temps) {
      let st;
      try {
        st = fs.lstatSync(file);
      } catch (e) {
        if (e.code === 'ENOENT') continue;
        throw e;
      }
      if (!st.isFile()) throw new Error(`${file} is ${fileKind(st)}, not a regular file: refusing to replace it`);
    }
    for (const [tmp, file] of temps) {
      fs.renameSync(tmp, file);
      replaced.push(file);
    }
  } catch (e) {
    for (const [tmp, file] of temps) if (!replaced.includes(file)) fs.rmSync(tmp, { force: true });
    if (replaced.length) e.message += ` (already replaced: ${replaced.join(', ')}; the rest of the set is unchanged)`;
    throw e;
  }
}

/** Whether anything, a dangling link too, has the name `file`. */
export function lexists(file) {
  try {
    fs.lstatSync(file);
    return true;
  } catch (e) {
    if (e.code === 'ENOENT') return false;
    throw e;
  }
}

// ---- .npy (format version 1.0 and 2.0/3.0 headers) --------------------------------------

/** Parses an `.npy` file of little-endian f32 or u8 into { shape, data: Float32Array }. */
export function readNpy(bytes) {
  const magic = [0x93, 0x4e, 0x55, 0x4d, 0x50, 0x59];
  if (bytes.length < 10 || !magic.every((b, i) => bytes[i] === b))
    throw new Error('not an .npy file (no \\x93NUMPY magic)');
  const major = bytes[6];
  if (![1, 2, 3].includes(major)) throw new Error(`.npy format version ${major}: expected 1, 2 or 3`);
  if (major > 1 && bytes.length < 12) throw new Error('truncated .npy header');
  const view = new DataView(bytes.buffer, bytes.byteOffset, bytes.byteLength);
  const [headerLen, start] = major === 1 ? [view.getUint16(8, true), 10] : [view.getUint32(8, true), 12];
  if (start + headerLen > bytes.length) throw new Error('truncated .npy header');
  const header = new TextDecoder('latin1').decode(bytes.subarray(start, start + headerLen));
  const descr = /'descr':\s*'([^']+)'/.exec(header)?.[1];
  const fortran = /'fortran_order':\s*(True|False)/.exec(header)?.[1];
  const shapeText = /'shape':\s*\(([^)]*)\)/.exec(header)?.[1];
  if (!descr || !fortran || shapeText === undefined) throw new Error(`unreadable .npy header: ${header.trim()}`);
  if (fortran === 'True') throw new Error('Fortran-ordered .npy arrays are not supported: save it C-ordered');
  const dims = shapeText
    .split(',')
    .map((s) => s.trim())
    .filter(Boolean);
  if (!dims.every((d) => /^\d{1,9}$/.test(d)))
    throw new Error(`.npy shape (${shapeText}): expected non-negative integers`);
  const shape = dims.map(Number);
  const count = shape.reduce((a, b) => a * b, 1);
  if (!Number.isSafeInteger(count) || count > 2 ** 28)
    throw new Error(`.npy shape (${shapeText}): ${count} values, expected at most ${2 ** 28}`);
  const body = bytes.subarray(start + headerLen);
  let data;
  if (descr === '<f4') {
    if (body.length < count * 4) throw new Error(`truncated .npy data: ${body.length} bytes for ${count} f32 values`);
    data = new Float32Array(body.slice(0, count * 4).buffer);
  } else if (descr === '|u1' || descr === '<u1') {
    if (body.length < count) throw new Error(`truncated .npy data: ${body.length} bytes for ${count} u8 values`);
    data = Float32Array.from(body.subarray(0, count), (v) => v / 255);
  } else {
    throw new Error(`.npy dtype ${descr}: expected little-endian f32 ('<f4') or u8 ('|u1')`);
  }
  return { shape, data };
}

/** Serialises a C-ordered little-endian f32 array as `.npy` (version 1.0). */
export function npyBytes(shape, data) {
  const dims = shape.length === 1 ? `${shape[0]},` : shape.join(', ');
  let header = `{'descr': '<f4', 'fortran_order': False, 'shape': (${dims}), }`;
  const pad = 64 - ((10 + header.length + 1) % 64);
  header += ' '.repeat(pad % 64) + '\n';
  const out = new Uint8Array(10 + header.length + data.length * 4);
  out.set([0x93, 0x4e, 0x55, 0x4d, 0x50, 0x59, 1, 0]);
  new DataView(out.buffer).setUint16(8, header.length, true);
  out.set(new TextEncoder().encode(header), 10);
  out.set(new Uint8Array(data.buffer, data.byteOffset, data.length * 4), 10 + header.length);
  return out;
}
