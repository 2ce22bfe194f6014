// The alignment's verdict and the photos' confidence, in a photographer's words. The core writes
// into cameras.json `"verdict": {"status": "good" | "doubtful" | "failed", "reasons": [{code,
// message, photos: [names], pairs: [[a, b]]}]}` and per photo `"rotation_sigma_deg"` (how firmly
// the overlaps hold its rotation). verdictModel (pure, unit-tested in tests/e2e/modules.test.mjs)
// turns them into what the page shows; showVerdict draws it: nothing while the core writes no
// verdict, a quiet line when it is good, a box with the reasons and the photos named otherwise;
// the photos concerned and the weakly held ones are marked in the photo list.

/** A photo is weakly held when its rotation σ exceeds this (degrees)… */
export const WEAK_SIGMA_DEG = 0.1;
/** …or this many times the set's median σ (one photo much looser than the rest). */
export const WEAK_SIGMA_RATIO = 4;

const TITLES = {
  doubtful: 'This panorama may be wrong',
  failed: 'This panorama is wrong',
};

const INTROS = {
  doubtful: 'The stitch finished, but the photos do not fit together as well as they should. Look at the places below in the viewer before you use it.',
  failed: 'The photos could not be fitted together: the result will show doubled or bent things.',
};

/** What to try, when a reason carries no suggestion of its own: with the capture grid shown… */
const GENERAL_ADVICE = 'Things to try: set Grid accuracy to “rough” (it searches every overlap first), check the order of the photos named (drag the thumbnails), check the field of view, or leave out a photo that does not belong to this panorama.';
/** …and in Automatic mode, where neither the order nor Grid accuracy is shown or matters. */
const AUTOMATIC_ADVICE = 'Things to try: check that every photo was taken from the same spot and overlaps its neighbours by about a third, give the field of view if you know it, or leave out a photo that does not belong to this panorama.';

/**
 * The core's advice (written for the command line too) for the page: [pattern, the page's words
 * in every mode, in Automatic mode] — Automatic hides the grid's controls, and there the photos'
 * order does not matter.
 */
const ADVICE = [
  [/\. Check the order of the photos, or try rough grid accuracy(?: \(--search-range 10\))?; a photo of another scene does not belong/g,
    '. Check the order of the photos, or try Grid accuracy “rough”; a photo of another scene does not belong',
    '. A photo of another scene does not belong here: leave it out'],
  [/\bif (it|they) belongs?, check the order of the photos or try rough grid accuracy; otherwise /g, null, ''],
  [/: check the order of these photos, or try rough grid accuracy/g, ': check the order of these photos, or try Grid accuracy “rough”', ': look at these overlaps in the viewer'],
  [/\. Try rough grid accuracy, or --distortion none for a lens without distortion/g,
    '. Try Grid accuracy “rough”', '. Check that all the photos were taken with the same lens'],
  [/\s*\(--[a-z-]+(?: [^)\s]+)?\)/g, '', ''],
];

/** Parenthesised figures ("(overlap residual up to 95 % …)"): the details behind "why". */
const FIGURES = /\s*\(([^()]*\d[^()]*)\)/g;

/**
 * A core message for the page in `mode` ('automatic' | 'grid' | 'init'): {text, figures} with the
 * advice naming only the controls shown, and the figures taken out of the main text.
 */
export function forMode(message, mode = 'grid') {
  let s = String(message ?? '');
  for (const [re, all, auto] of ADVICE) {
    const to = mode === 'automatic' ? auto : all;
    if (to != null) s = s.replace(re, to);
  }
  const figures = [];
  s = s.replace(FIGURES, (_, f) => { figures.push(f); return ''; });
  s = s.replace(/\s{2,}/g, ' ').trim();
  return { text: s, figures };
}

/** The name of photo `p` (a name, or an index into cams.images). */
function photoName(cams, p) {
  if (typeof p === 'number') return cams.images?.[p]?.name ?? `photo ${p + 1}`;
  return String(p);
}

/** Photos whose rotation σ is large: [{name, index, sigma}] (see WEAK_SIGMA_DEG, WEAK_SIGMA_RATIO). */
export function weakPhotos(cams) {
  const ims = cams?.images ?? [];
  const s = ims.map((im) => im.rotation_sigma_deg).filter((x) => Number.isFinite(x) && x > 0).sort((a, b) => a - b);
  if (!s.length) return [];
  const median = s[Math.floor(s.length / 2)];
  const limit = Math.min(WEAK_SIGMA_DEG, WEAK_SIGMA_RATIO * median);
  return ims
    .map((im, index) => ({ name: im.name, index, sigma: im.rotation_sigma_deg }))
    .filter((w) => Number.isFinite(w.sigma) && w.sigma > limit);
}

/** "0.12°" or "0.003°". */
const deg = (x) => `${x >= 0.1 ? x.toFixed(2) : x.toPrecision(2)}°`;

/**
 * What the page shows for a result: null when cameras.json has no verdict and no weak photo;
 * else {status: 'good' | 'doubtful' | 'failed' | null, title, intro, reasons: [{code, text,
 * photos: [names], pairs: [[a, b]], why: [the figures behind the words]}], notes: [the same], advice, flagged:
 * [names], weak: [{name, index, sigma}], weakText}. `mode` is how the stitch started
 * ('automatic' | 'grid'): the words and advice name only the controls that mode shows.
 */
export function verdictModel(cams, { mode = 'grid' } = {}) {
  const v = cams?.verdict;
  const known = v && ['good', 'doubtful', 'failed'].includes(v.status);
  const weak = weakPhotos(cams);
  if (!known && !weak.length) return null;
  const item = (r) => {
    const pairs = (Array.isArray(r?.pairs) ? r.pairs : []).filter((p) => Array.isArray(p) && p.length === 2).map(([a, b]) => [photoName(cams, a), photoName(cams, b)]);
    const photos = [...new Set([...(Array.isArray(r?.photos) ? r.photos.map((p) => photoName(cams, p)) : []), ...pairs.flat()])];
    const { text, figures } = forMode(r?.message ?? r?.code ?? '', mode);
    return { code: String(r?.code ?? ''), text, why: figures, suggestion: r?.suggestion ? forMode(r.suggestion, mode).text : null, photos, pairs };
  };
  const reasons = (known && Array.isArray(v.reasons) ? v.reasons : []).map(item);
  // Notes (a photo of another scene, rightly left out) do not put the panorama in doubt; the
  // placement's own words for each photo are the "why" behind them.
  const notes = (known && Array.isArray(v.notes) ? v.notes : []).map((r) => {
    const n = item(r);
    const why = n.photos.map((name) => {
      const im = (cams.images ?? []).find((e) => e.name === name);
      return im?.unplaced_reason ? `${name}: ${im.unplaced_reason}` : null;
    }).filter(Boolean);
    return { ...n, why: [...why, ...n.why] };
  });
  const status = known ? v.status : null;
  const bad = status === 'doubtful' || status === 'failed';
  const flagged = bad ? [...new Set(reasons.flatMap((r) => r.photos))] : [];
  const weakText = weak.length
    ? `Weakly held (the overlaps barely fix ${weak.length === 1 ? 'its' : 'their'} rotation): ${weak.map((w) => `${w.name} (±${deg(w.sigma)})`).join(', ')}. Look at ${weak.length === 1 ? 'it' : 'them'} in the viewer.`
    : '';
  return {
    status,
    title: bad ? TITLES[status] : status === 'good' ? 'The photos fit together.' : '',
    intro: bad ? INTROS[status] : '',
    reasons,
    notes,
    advice: bad && !reasons.some((r) => r.suggestion) ? (mode === 'automatic' ? AUTOMATIC_ADVICE : GENERAL_ADVICE) : '',
    flagged,
    weak,
    weakText,
  };
}

/** The photos of a reason in words: "Between a.jpg and b.jpg." and the others as "Photo: c.jpg." */
export function photosText(r) {
  const inPairs = new Set(r.pairs.flat());
  const alone = r.photos.filter((p) => !inPairs.has(p));
  const list = (xs) => (xs.length === 1 ? xs[0] : `${xs.slice(0, -1).join(', ')} and ${xs.at(-1)}`);
  const parts = [];
  if (r.pairs.length) parts.push(`Between ${r.pairs.map(([a, b]) => `${a} and ${b}`).join('; between ')}.`);
  if (alone.length) parts.push(`${alone.length === 1 ? 'Photo' : 'Photos'}: ${list(alone)}.`);
  return parts.join(' ');
}

/** Appends to `parent` the figures behind its words, folded under "why". */
function whyOf(parent, lines) {
  if (!lines?.length) return;
  const d = document.createElement('details');
  d.className = 'why';
  const s = document.createElement('summary');
  s.textContent = 'why';
  d.append(s, ...lines.map((w) => Object.assign(document.createElement('div'), { textContent: w })));
  parent.append(' ', d);
}

/**
 * Draws `model` (verdictModel) into `box` (an element; hidden when there is nothing to say) and
 * marks the photo list: each `li` of `thumbs` whose photo (by `idOf(name)` → data-id) is flagged
 * gets the class "flagged", a weakly held one "weak" (with its σ as a title).
 */
export function showVerdict(box, model, thumbs, idOf) {
  box.replaceChildren();
  box.className = 'verdict';
  delete box.dataset.status;
  for (const li of thumbs?.querySelectorAll('li') ?? []) {
    li.classList.remove('flagged', 'weak');
    li.removeAttribute('title');
  }
  if (!model) {
    box.hidden = true;
    return;
  }
  box.hidden = false;
  if (model.status) box.dataset.status = model.status;
  const bad = model.status === 'doubtful' || model.status === 'failed';
  box.classList.add(bad ? `verdict-${model.status}` : 'verdict-quiet');
  if (bad) box.setAttribute('role', 'alert');
  else box.removeAttribute('role');
  const add = (tag, text, cls) => {
    const e = document.createElement(tag);
    e.textContent = text;
    if (cls) e.className = cls;
    box.append(e);
    return e;
  };
  if (model.title) add(bad ? 'h3' : 'p', model.title, bad ? '' : 'hint');
  if (model.intro) add('p', model.intro);
  if (bad && model.reasons.length) {
    const ul = add('ul', '');
    for (const r of model.reasons) {
      const li = document.createElement('li');
      li.dataset.code = r.code;
      li.append(document.createTextNode(r.text));
      const p = photosText(r);
      if (p) {
        const s = document.createElement('span');
        s.className = 'photos';
        s.textContent = ` ${p}`;
        li.append(s);
      }
      whyOf(li, r.why);
      if (r.suggestion) {
        const s = document.createElement('div');
        s.className = 'suggestion';
        s.textContent = r.suggestion;
        li.append(s);
      }
      ul.append(li);
    }
  }
  if (model.advice) add('p', model.advice, 'advice');
  for (const n of model.notes ?? []) {
    const p = add('p', n.text, 'verdict-note');
    p.dataset.code = n.code;
    whyOf(p, n.why);
  }
  if (model.weakText) add('p', model.weakText, 'weak-text');
  for (const [names, cls] of [[model.flagged, 'flagged'], [model.weak.map((w) => w.name), 'weak']]) {
    for (const name of names) {
      const id = idOf(name);
      const li = id != null && thumbs?.querySelector(`li[data-id="${id}"]`);
      if (li) li.classList.add(cls);
    }
  }
  for (const w of model.weak) {
    const id = idOf(w.name);
    const li = id != null && thumbs?.querySelector(`li[data-id="${id}"]`);
    if (li) li.title = `Weakly held: its rotation is known to about ±${deg(w.sigma)}`;
  }
}
