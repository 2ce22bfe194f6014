// The capture-grid editor: the Rows text box and the rows table (kept in step both ways), the
// presets, Add row / remove, the field-of-view box, and the summary line ("3 rows, 28 positions —
// matches the 28 photos; neighbours overlap by at least 30 %", or the gaps the preview shows). Any edit drops a cameras.json start (app.init) and redraws the preview.
// Parsing is grid.js's parseGrid, the core's grammar (tests/e2e/grid.test.mjs holds them equal).

import { parseGrid, formatGrid, gridCount, gridOverlaps, presetRows } from './grid.js';
import { app, el, currentRows } from './state.js';
import { drawPreview } from './preview.js';

/** The grid (and the field of view, when given) from the hooks or the sample; throws on bad text. */
export function setGrid(text, hfov) {
  const rows = parseGrid(text); // throws with a plain-words message
  app.init = null;
  el.grid.value = formatGrid(rows);
  if (hfov != null) {
    const h = Number(hfov);
    if (!Number.isFinite(h) || h <= 0 || h >= 180) throw new Error('The field of view must be a number of degrees between 0 and 180.');
    el.hfov.value = h;
    app.hfovFromUser = true;
  }
  el.preset.value = '';
  renderRowsTable(rows);
  updateGridSummary();
  drawPreview();
}

export function renderRowsTable(rows) {
  el.rows.replaceChildren();
  rows.forEach((r, i) => {
    const tr = document.createElement('tr');
    const cell = (key, step) => {
      const td = document.createElement('td');
      const inp = document.createElement('input');
      inp.type = 'number';
      inp.step = step;
      inp.value = r[key] ?? '';
      if (key === 'step') {
        inp.placeholder = 'full turn';
        inp.className = 'step';
      }
      inp.setAttribute('aria-label', `row ${i + 1} ${{ pitch: 'pitch', count: 'count', yaw0: 'yaw of its first photo', step: 'yaw step' }[key]}`);
      inp.addEventListener('input', () => {
        app.init = null;
        const cur = currentRows() || rows;
        const v = inp.value.trim();
        // An empty step means a full turn (360° / count).
        cur[i] = { ...cur[i], [key]: key === 'step' && (v === '' || Number(v) === 0) ? undefined : Number(v) };
        el.grid.value = formatGrid(cur);
        updateGridSummary();
        drawPreview();
      });
      td.append(inp);
      return td;
    };
    const th = document.createElement('td');
    th.textContent = i + 1;
    const del = document.createElement('td');
    const b = document.createElement('button');
    b.type = 'button';
    b.textContent = '✕';
    b.className = 'remove';
    b.title = `remove row ${i + 1}`;
    b.setAttribute('aria-label', `remove row ${i + 1}`);
    b.addEventListener('click', () => {
      const cur = currentRows() || rows;
      cur.splice(i, 1);
      if (!cur.length) cur.push({ pitch: 0, count: Math.max(1, app.images.length), yaw0: 0 });
      el.grid.value = formatGrid(cur);
      renderRowsTable(cur);
      updateGridSummary();
      drawPreview();
    });
    del.append(b);
    tr.append(th, cell('pitch', 'any'), cell('count', 1), cell('yaw0', 'any'), cell('step', 'any'), del);
    el.rows.append(tr);
  });
}

/** With a fresh set of photos whose count does not match the grid, falls back to one row of N. */
export function autoPreset() {
  const rows = currentRows();
  const n = app.images.length;
  if (n && (!rows || gridCount(rows) !== n)) {
    const r = presetRows('row', n);
    el.grid.value = formatGrid(r);
    renderRowsTable(r);
  }
  updateGridSummary();
  drawPreview();
}

export function updateGridSummary() {
  const n = app.images.length;
  let rows;
  try {
    rows = parseGrid(el.grid.value);
  } catch (e) {
    el.gridSummary.textContent = e.message;
    return;
  }
  const c = gridCount(rows);
  const plural = (k, w) => `${k} ${w}${k === 1 ? '' : 's'}`;
  let text = `${plural(rows.length, 'row')}, ${plural(c, 'position')}`;
  if (n) text += c === n ? ` — matches the ${plural(n, 'photo')}` : ` — but there ${n === 1 ? 'is' : 'are'} ${plural(n, 'photo')}`;
  text += overlapWords(rows);
  el.gridSummary.textContent = `${text}.`;
}

/** What the grid preview shows about the overlaps, in words: gaps, thin overlaps, or how much. */
function overlapWords(rows) {
  const hfov = Number(el.hfov.value);
  if (!(hfov > 0 && hfov < 180)) return '';
  const im = app.images[0];
  const o = gridOverlaps(rows, hfov, im ? im.height / im.width : 0.75);
  const pct = (f) => `${Math.round(100 * f)} %`;
  const gaps = o.rows.filter((r) => r.least <= 0);
  const apart = o.between.filter((b) => b.most <= 0);
  const thin = o.rows.filter((r) => r.least > 0 && r.least < 0.1);
  const and = (v) => (v.length > 1 ? `${v.slice(0, -1).join(', ')} and ${v[v.length - 1]}` : `${v[0]}`);
  const rowNames = (list) => (o.rows.length > 1 || apart.length ? `row${list.length > 1 ? 's' : ''} ${and(list.map((g) => g.row + 1))}` : 'the row');
  const words = [];
  if (gaps.length) {
    words.push(`but at ${hfov}° neighbours in ${rowNames(gaps)} do not overlap (photos ${gaps[0].pair.join(' and ')}: a gap the preview shows in black) — add photos to ${gaps.length > 1 ? 'those rows' : 'the row'}, or check the field of view`);
  }
  if (apart.length) words.push(`rows ${apart.map((b) => b.rows.map((r) => r + 1).join(' and ')).join(', ')} do not overlap — add a row between them, or check the pitches`);
  if (thin.length) words.push(`neighbours in ${rowNames(thin)} overlap by only ${pct(Math.min(...thin.map((g) => g.least)))} (about a third is best)`);
  if (words.length) return `${gaps.length ? ',' : ';'} ${words.join('; ')}`;
  if (!o.rows.length) return '';
  const least = Math.min(...o.rows.map((r) => r.least));
  return `; neighbours overlap by at least ${pct(least)}`;
}

/** The summary line while the next stitch starts from a cameras.json instead of the grid. */
export function showInitSummary(label) {
  el.gridSummary.textContent = `Starting from ${label} (its rotations and intrinsics); edit the grid to use the grid instead.`;
}

/** Listeners of the text box, the field of view, the presets and Add row. */
export function setupGridEditor() {
  el.grid.addEventListener('input', () => {
    app.init = null;
    const rows = currentRows();
    if (rows) renderRowsTable(rows);
    el.preset.value = '';
    updateGridSummary();
    drawPreview();
  });
  el.hfov.addEventListener('input', () => {
    app.init = null;
    app.hfovFromUser = true;
    el.hfovSource.textContent = '';
    updateGridSummary();
    drawPreview();
  });
  el.preset.addEventListener('change', () => {
    app.init = null;
    const rows = presetRows(el.preset.value, app.images.length || 8);
    if (!rows) return;
    el.grid.value = formatGrid(rows);
    renderRowsTable(rows);
    updateGridSummary();
    drawPreview();
  });
  el.addRow.addEventListener('click', () => {
    app.init = null;
    const rows = currentRows() || [];
    rows.push({ pitch: rows.length ? rows[rows.length - 1].pitch + 30 : 0, count: 8, yaw0: 0 });
    el.grid.value = formatGrid(rows);
    renderRowsTable(rows);
    updateGridSummary();
    drawPreview();
  });
}
