// The page's grid parser (www/grid.js `parseGrid`, run on the main thread for the editor's
// instant feedback) against the core's own (`Grid::parse` in the adjacency module, exported by the wasm
// module as `parseGrid`): over hand-picked edge cases and a few thousand random strings from the
// grammar's alphabet, both must accept with equal rows ({pitch, count, yaw0, step?}, compared with
// Object.is, so -0 ≠ 0) or both refuse. Rust is the reference.
//
//   node --test tests/e2e/grid.test.mjs        (needs pkg/: npm run build)
// Env: SPHEREMOSAIC_GRID_SEED=N  seed of the random corpus (default 15);
//      SPHEREMOSAIC_GRID_N=N     random strings of each kind (default 2500).
import { test, before } from 'node:test';
import assert from 'node:assert/strict';
import { existsSync, readFileSync } from 'node:fs';
import { join, resolve } from 'node:path';
import { fileURLToPath, pathToFileURL } from 'node:url';
import { parseGrid as jsParse } from '../../www/grid.js';
import { rng } from './lib.mjs';

const ROOT = resolve(fileURLToPath(new URL('../..', import.meta.url)));
const SEED = Number(process.env.SPHEREMOSAIC_GRID_SEED || 15);
const N = Number(process.env.SPHEREMOSAIC_GRID_N || 2500);
let rustParse;

before(async () => {
  const wasm = join(ROOT, 'pkg', 'spheremosaic_bg.wasm');
  assert.ok(existsSync(wasm), 'pkg/ is missing: run `npm run build` first');
  const pkg = await import(pathToFileURL(join(ROOT, 'pkg', 'spheremosaic.js')).href);
  pkg.initSync({ module: readFileSync(wasm) });
  rustParse = pkg.parseGrid;
});

function outcome(parse, text) {
  try {
    return { rows: parse(text) };
  } catch (e) {
    assert.ok(e instanceof Error && e.message, `a refusal must be an Error with a message, got ${e}`);
    return { error: e.message };
  }
}

/** Asserts JS and Rust agree on `text`; returns whether they accept it. */
function agree(text) {
  const rs = outcome(rustParse, text);
  const js = outcome(jsParse, text);
  const t = JSON.stringify(text);
  if (rs.rows) {
    assert.ok(js.rows, `JS refuses ${t}, which Rust accepts as ${JSON.stringify(rs.rows)}. JS: ${js.error}`);
    assert.deepStrictEqual(js.rows, rs.rows, `JS and Rust read ${t} differently`);
    return true;
  }
  assert.ok(js.error, `JS accepts ${t} as ${JSON.stringify(js.rows)}, which Rust refuses: ${rs.error}`);
  return false;
}

// Hand-picked: [text, accepted by the core] (the expectation keeps the corpus honest: a case
// meant to be refused that both parsers accepted would otherwise pass unnoticed).
const EDGE = [
  // plain rows, spaces, empty rows, trailing commas
  ['0:8', true], ['-30:8,0:12,30:8', true], [' -30:8 , 0:12:15 ,30:8 ', true], ['0 : 8 : 15', true],
  ['0:8,', true], [',0:8', true], ['0:8,,30:8', true], [' , 0:8 , ', true], ['0:8, ,30:8', true],
  ['', false], [' ', false], [',', false], [' , , ', false], ['\t\n', false],
  // signs and number syntax
  ['+5:3', true], ['0:+5', true], ['-0:3', true], ['0:3:-0', true], ['0:3:+0', true],
  ['5.:3', true], ['.5:3', true], ['-.5:3', true], ['1e1:3', true], ['1E1:3', true], ['1e-400:3', true],
  ['1.e1:3', true], ['0:3:1e2', true], ['0:3:-1e3', false], ['0:3:12345678901234567890', false],
  ['0:3:0.1000000000000000055511151231257827', true], ['0:00003', true], ['007:3', true],
  ['0x10:3', false], ['0:0x10', false], ['0b1:2', false], ['0o7:2', false], ['0:3:0x1', false],
  ['.:3', false], ['+:3', false], ['-:3', false], ['e1:3', false], ['1e:3', false], ['1e+:3', false],
  ['1_0:3', false], ['1,5:3', false], ['1 0:3', false], ['--1:3', false], ['+-1:3', false],
  ['Infinity:3', false], ['-Infinity:3', false], ['inf:3', false], ['infinity:3', false], ['nan:3', false],
  ['NaN:3', false], ['0:3:Infinity', false], ['0:3:nan', false], ['1e400:3', false], ['0:3:1e309', false],
  ['0:3:0:1e309', false],
  // pitch range
  ['90:1', true], ['-90:1', true], ['90.0001:1', false], ['-90.0001:1', false], ['90.000000000000001:1', true], ['90.00000000000002:1', false],
  ['1e2:1', false], ['9e1:1', true],
  // counts
  ['0:1', true], ['0:10000', true], ['0:0', false], ['0:10001', false], ['0:1.5', false], ['0:5.', false],
  ['0:5.0', false], ['0:1e1', false], ['0:-1', false], ['0:-0', false], ['0:+0', false], ['0:', false],
  ['0: ', false], ['0:+', false], ['0:99999999999999999999999', false], ['0:Infinity', false], ['0:0x10', false],
  // steps
  ['0:6:0:20', true], ['0:6:-50:20', true], ['0:3:0:360', true], ['0:3:0:-360', true], ['0:3:0:-0.5', true],
  ['0:3:0:0', false], ['0:3:0:-0', false], ['0:3:0:361', false], ['0:3:0:-361', false], ['0:3:0:360.0000001', false],
  ['0:3:0:', false], ['0:3::20', false], ['0:3:x:20', false], ['0:4:0:400', false],
  // absurd but finite numbers (issue 19): yaw offsets within ±360°, steps of at least 0.1°
  ['0:3:360', true], ['0:3:-360', true], ['0:3:360.0000001', false], ['0:8:1e308', false], ['0:8:-1e308', false],
  ['0:3:0:0.1', true], ['0:3:0:-0.1', true], ['0:3:0:0.0999', false], ['0:3:0:1e-300', false], ['0:3:0:-1e-300', false],
  ['0:3:360:360', true], ['0:3:-360:-0.1', true],
  // field counts
  ['0', false], ['0:8:', false], ['1:2:3:4:5', false], ['1:2:3:4:', false], ['::', false], [':8', false],
  ['0:8:0:20:', false], ['0:8,1:2:3:4:5', false], ['zero:8', false], ['zero:eight', false],
  // whitespace the two languages trim differently (Rust: Unicode White_Space)
  ['\u00a00:8\u00a0', true], ['\u20030:8', true], ['\u30000:8', true], ['\u00850:8', true], ['0:8\u0085', true],
  ['0\u2028:8', true], ['\ufeff0:8', false], ['0:8\ufeff', false], ['0:\u200b8', false], ['0\u180e:8', false],
  // other characters
  ['0:8;30:8', false], ['0:8 30:8', false], ['0:٨', false], ['０:8', false], ['0:8\u0000', false],
];

test('grid: hand-picked edge cases, JS and Rust agree', () => {
  for (const [text, accepted] of EDGE) {
    const got = agree(text);
    assert.equal(got, accepted, `${JSON.stringify(text)}: both ${got ? 'accept' : 'refuse'} it, the corpus expected the opposite`);
  }
  console.log(`grid corpus: ${EDGE.length} hand-picked cases`);
});

test('grid: random strings from the grammar\'s alphabet, JS and Rust agree', () => {
  const r = rng(SEED);
  const pick = (a) => a[Math.floor(r() * a.length)];
  const int = (lo, hi) => lo + Math.floor(r() * (hi - lo + 1));
  // Characters: weighted towards what the grammar uses, so some strings parse.
  const CHARS = [...'0123456789'.repeat(4), ...':'.repeat(12), ...',,,,..-+  ', 'e', 'E', 'x', 'b', 'I', 'n', 'f',
    'a', '_', '\t', '\u00a0', '\u0085', '\ufeff', '\u3000', '\u200b'];
  // Fields: mostly numbers the grammar takes, and near-numbers of every kind it meets.
  const sign = () => pick(['', '', '+', '-']);
  const odd = () => pick(['0x10', '0b1', '0o7', 'Infinity', '-Infinity', 'inf', 'nan', '1_0', '1e400', '', ' ', '.',
    '1e', '+', '-', '--1', '5 5', '0', '-0', '+0', '10000', '10001', '360', '-360', '361', '90', '-90', '90.0001']);
  const number = () => {
    switch (int(0, 9)) {
      case 0: case 1: case 2: case 3: return String(int(-100, 100));
      case 2: return (r() * 200 - 100).toFixed(int(0, 6));
      case 3: return `${sign()}${int(0, 99)}${pick(['e', 'E'])}${sign()}${int(0, 3)}`;
      case 4: return `${sign()}${pick(['', String(int(0, 9))])}.${pick(['', String(int(0, 99))])}`;
      case 5: return `${int(0, 9)}${pick(['', '.', '5', 'e1', ' ', 'x'])}${int(0, 9)}`;
      default: return odd();
    }
  };
  const count = () => (r() < 0.75 ? `${pick(['', '', '', '+', '0'])}${int(1, 30)}` : pick([number(), odd(), '1.5', '5.', '1e1']));
  const pad = () => (r() < 0.9 ? '' : pick([' ', '  ', '\t', '\u00a0', '\u0085', '\ufeff', '\u3000']));
  const row = () => {
    const fields = [number(), count(), number(), number(), number()].slice(0, pick([1, 2, 2, 2, 3, 3, 3, 4, 4, 4, 5]));
    return fields.map((f) => pad() + f + pad()).join(':');
  };
  const kinds = {
    characters: () => Array.from({ length: int(1, 14) }, () => pick(CHARS)).join(''),
    rows: () => Array.from({ length: r() < 0.05 ? 0 : int(1, 3) }, () => (r() < 0.05 ? pad() : row())).join(','),
  };
  // Both outcomes must be represented, or the comparison proves little (random characters are
  // mostly refused: ~1.5 % parse; the rows ~9 %).
  const least = { characters: N / 250, rows: N / 20 };
  for (const [kind, make] of Object.entries(kinds)) {
    let accepted = 0;
    for (let i = 0; i < N; i++) if (agree(make())) accepted++;
    console.log(`grid corpus: ${N} random ${kind} strings (seed ${SEED}), ${accepted} accepted by both, ${N - accepted} refused by both`);
    assert.ok(accepted >= least[kind] && N - accepted >= N / 20, `${kind}: ${accepted} of ${N} accepted`);
  }
});
