// The capture-grid editor: the Rows text box and the rows table (kept in step both ways), the
// presets, Add row / remove, the field-of-view box, and the summary line ("3 rows, 28 positions —
// matches the 28 photos"). Any edit drops a cameras.json start (app.init) and redraws the preview.
// Parsing is grid.js's parseGrid, the core's grammar (tests/e2e/grid.test.mjs holds them equal).

import { parseGrid, formatGrid, gridCount, presetRows } from './grid.js';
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
      if (key === 'step') inp.placeholder = 'full turn';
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
    b.textContent = 'remove';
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
  el.gridSummary.textContent = `${rows.length} row${rows.length > 1 ? 's' : ''}, ${c} position${c > 1 ? 's' : ''}` +
    (n ? (c === n ? ` — matches the ${n} photos.` : ` — but there are ${n} photos.`) : '.');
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
