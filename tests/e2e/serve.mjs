// The very server `make demo` runs (python3 -m http.server on 127.0.0.1) on a free port, for the
// end-to-end tests.
import net from 'node:net';
import { chromium } from 'playwright-core';
import { spawn } from 'node:child_process';
import path from 'node:path';
import { fileURLToPath } from 'node:url';

const www = path.join(path.dirname(fileURLToPath(import.meta.url)), '..', '..', 'www');

export async function serve() {
  const port = await new Promise((resolve) => {
    const probe = net.createServer().listen(0, '127.0.0.1', () => {
      const p = probe.address().port;
      probe.close(() => resolve(p));
    });
  });
  const child = spawn('python3', ['-m', 'http.server', String(port), '--bind', '127.0.0.1', '--directory', www], {
    stdio: 'ignore',
  });
  const url = `http://127.0.0.1:${port}/`;
  for (let i = 0; i < 100; i++) {
    try {
      if ((await fetch(url)).ok) return { url, close: () => child.kill() };
    } catch {
      /* not up yet */
    }
    await new Promise((r) => setTimeout(r, 100));
  }
  child.kill();
  throw new Error('the demo server did not come up');
}

const CHROMIUM = process.env.CHROMIUM ?? '/usr/bin/chromium';

/**
 * The demo served and Debian's Chromium launched headless with `flags` (beside the sandbox and
 * /dev/shm ones a container needs), both closed when the test `t` ends.
 */
export async function launch(t, flags) {
  const server = await serve();
  const browser = await chromium.launch({
    executablePath: CHROMIUM,
    args: ['--no-sandbox', '--disable-dev-shm-usage', ...flags],
  });
  t.after(async () => {
    await browser.close();
    server.close();
  });
  return { url: server.url, browser };
}
