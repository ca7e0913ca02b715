// Starts a real hatpd on an ephemeral port with a temporary data directory (tests only).
import { spawn } from 'node:child_process';
import { mkdtempSync, readFileSync, existsSync, rmSync, openSync, closeSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join } from 'node:path';
import { setTimeout as delay } from 'node:timers/promises';

export function hatpdPath() {
  const path = process.env.HATPD;
  if (!path) throw new Error('set HATPD to the hatpd binary');
  return path;
}

export async function startHatpd(extra = [], env = process.env) {
  const dir = mkdtempSync(join(tmpdir(), 'hatp-jsclient-'));
  const portFile = join(dir, 'port');
  const log = openSync(join(dir, 'log.txt'), 'w');
  const proc = spawn(hatpdPath(), ['--listen', '127.0.0.1:0', '--data-dir', dir, '--port-file', portFile,
    '--heartbeat-ms', '500', ...extra], { stdio: ['ignore', log, log], env });
  closeSync(log);
  let exited = false;
  proc.on('exit', () => { exited = true; });
  const deadline = Date.now() + 20000;
  while (Date.now() < deadline) {
    if (existsSync(portFile)) {
      const port = readFileSync(portFile, 'utf8').trim();
      return {
        url: `http://127.0.0.1:${port}`,
        async stop() {
          if (!exited) {
            const done = new Promise((r) => proc.once('exit', r));
            proc.kill('SIGTERM');
            await done;
          }
          rmSync(dir, { recursive: true, force: true });
        },
      };
    }
    if (exited) throw new Error(`hatpd exited: ${readFileSync(join(dir, 'log.txt'), 'utf8')}`);
    await delay(20);
  }
  proc.kill('SIGKILL');
  throw new Error('hatpd did not start');
}
