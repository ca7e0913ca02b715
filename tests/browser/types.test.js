// The JavaScript client's TypeScript declarations (clients/js/src/hatp.d.ts) compile, in
// strict mode, against the usage in clients/js/test/types/usage.ts.
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { spawnSync } from 'node:child_process';
import { existsSync } from 'node:fs';
import { fileURLToPath } from 'node:url';

const tsc = fileURLToPath(new URL('node_modules/typescript/bin/tsc', import.meta.url));
const project = fileURLToPath(new URL('../../clients/js/test/types/tsconfig.json', import.meta.url));

test('hatp.d.ts type-checks the client usage (tsc --strict)', () => {
  assert.ok(existsSync(tsc), "typescript is not installed: run 'npm ci' in tests/browser (scripts/setup.sh test does)");
  const r = spawnSync(process.execPath, [tsc, '-p', project], { encoding: 'utf8' });
  assert.equal(r.status, 0, `tsc failed:\n${r.stdout}${r.stderr}`);
});
