// The package as a user installs it (issue 31): `npm pack` of the checkout, `npm install` of the
// tarball into a fresh project outside the repository (no network: the package has no runtime
// dependencies), then the README's library snippet and the `spheremosaic-node` command run
// there, resolved through the package's exports map and bin, not through relative paths.
//
//   node --test tests/e2e/package.test.mjs   (needs pkg-node/: npm run build; cargo for the set)
import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import { spawnSync } from 'node:child_process';
import { cpSync, existsSync, mkdirSync, mkdtempSync, readFileSync, readdirSync, rmSync, writeFileSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join, resolve } from 'node:path';
import { fileURLToPath } from 'node:url';

const ROOT = resolve(fileURLToPath(new URL('../..', import.meta.url)));
let work, project, shots;

function run(cmd, args, cwd) {
  const r = spawnSync(cmd, args, { cwd, encoding: 'utf8', env: { ...process.env, npm_config_audit: 'false', npm_config_fund: 'false', npm_config_update_notifier: 'false' } });
  return { code: r.status, out: r.stdout ?? '', err: r.stderr ?? '' };
}

/** The README's snippet (its `import … from 'spheremosaic'` line and the alignment after it). */
function readmeSnippet() {
  const readme = readFileSync(join(ROOT, 'README.md'), 'utf8');
  const lines = readme.split('\n');
  const i = lines.findIndex((l) => /^import \{.*\} from 'spheremosaic';/.test(l));
  assert.ok(i >= 0, 'the README has no `import … from \'spheremosaic\'` line');
  return lines.slice(i, i + 2).map((l) => l.replace(/\s+\/\/.*$/, '')).join('\n');
}

before(() => {
  assert.ok(existsSync(join(ROOT, 'pkg-node', 'spheremosaic_bg.wasm')), 'pkg-node/ is missing: run `npm run build` first');
  work = mkdtempSync(join(tmpdir(), 'spheremosaic-package-'));
  shots = join(work, 'shots');
  const s = spawnSync('cargo', ['run', '--release', '--quiet', '--', 'synth', shots, '--grid', '0:8', '--hfov', '70', '--width', '320', '--height', '240', '--seed', '5'], { cwd: ROOT, stdio: ['ignore', 'inherit', 'inherit'] });
  assert.equal(s.status, 0, 'synth failed');
  const packed = run('npm', ['pack', '--pack-destination', work, '--json'], ROOT);
  assert.equal(packed.code, 0, packed.err);
  const [{ filename }] = JSON.parse(packed.out);
  project = join(work, 'project');
  writeFileSync(join(work, 'package.json'), '{}\n'); // (keeps npm from walking up past work/)
  mkdirSync(project, { recursive: true });
  writeFileSync(join(project, 'package.json'), JSON.stringify({ name: 'my-pano', version: '1.0.0', type: 'module', private: true }) + '\n');
  const inst = run('npm', ['install', '--offline', '--no-audit', '--no-fund', join(work, filename)], project);
  assert.equal(inst.code, 0, `npm install of the packed tarball: ${inst.err}`);
});

after(() => {
  if (work) rmSync(work, { recursive: true, force: true });
});

test('the packed tarball holds the library, its types, both wasm builds and the page, and no tests or sources', () => {
  const files = run('npm', ['pack', '--dry-run', '--json'], ROOT);
  assert.equal(files.code, 0, files.err);
  const names = JSON.parse(files.out)[0].files.map((f) => f.path);
  for (const need of ['js/node.mjs', 'js/browser.mjs', 'js/cli.mjs', 'js/spheremosaic.d.ts', 'pkg-node/spheremosaic_bg.wasm', 'pkg/spheremosaic_bg.wasm', 'www/index.html']) {
    assert.ok(names.includes(need), `${need} is not in the package`);
  }
  assert.ok(!names.some((n) => n.startsWith('src/') || n.startsWith('tests/') || n.startsWith('target/')), 'sources or tests in the package');
});

test('the README\'s library snippet runs from a project outside the repository', { timeout: 300_000 }, () => {
  const code = `${readmeSnippet()}
console.log(JSON.stringify({ n: cameras.images.length, f: cameras.intrinsics.f, render: typeof render }));
`;
  writeFileSync(join(project, 'snippet.mjs'), code);
  // The README's 'shots/' folder, beside the snippet.
  cpSync(shots, join(project, 'shots'), { recursive: true });
  const r = run('node', ['snippet.mjs'], project);
  assert.equal(r.code, 0, `the README's snippet failed outside the repository:\n${code}\n${r.err}`);
  const out = JSON.parse(r.out.trim().split('\n').pop());
  const truth = JSON.parse(readFileSync(join(shots, 'truth.json'), 'utf8'));
  assert.equal(out.n, 8);
  assert.equal(out.render, 'function');
  assert.ok(Math.abs(out.f / truth.intrinsics.f - 1) < 0.01, `f ${out.f} against ${truth.intrinsics.f}`);
  // It resolved the installed copy, not the checkout.
  const where = run('node', ['--input-type=module', '-e', "console.log(import.meta.resolve('spheremosaic'))"], project);
  assert.match(where.out, /node_modules\/spheremosaic\/js\/node\.mjs/);
});

test('the installed `spheremosaic-node` command stitches, as the README says', { timeout: 300_000 }, () => {
  const r = run('npx', ['--offline', '--no-install', 'spheremosaic-node', 'align', join(project, 'shots'), '--grid', '0:8', '--hfov', '70', '-q', '-o', join(project, 'cameras.json')], project);
  assert.equal(r.code, 0, r.err);
  const cams = JSON.parse(readFileSync(join(project, 'cameras.json'), 'utf8'));
  assert.equal(cams.images.length, 8);
  assert.ok(readdirSync(join(project, 'node_modules', '.bin')).includes('spheremosaic-node'));
});
