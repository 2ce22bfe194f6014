// Errors in a photographer's words: the core and the workers sometimes speak of their own
// machinery (API names, "render copies", "replicas", "split alignment"). showError() passes every
// message through plainWords(), which rewrites those phrases into what the page shows and what to
// do. A pure module (no DOM), unit-tested in tests/e2e/modules.test.mjs.

const RULES = [
  // the wasm API's names, when the core suggests a call the page makes for the user
  [/\bdescribe the capture grid \(setGrid\) or give a cameras\.json \(setInit\)/g, 'describe the capture grid (section 2) or drop a cameras.json with the photos'],
  [/\bcall setGrid or setInit first\b/g, 'describe the capture grid first'],
  [/\bcall setGrid, setInit or setAutomatic first\b/g, 'choose how the stitch starts (section 2) first'],
  [/,? give a cameras\.json \(setInit\) or let the photos place themselves \(setAutomatic\)/g, ', drop a cameras.json with the photos, or choose Automatic'],
  [/\bdescribe the capture grid \(setGrid\)/g, 'describe the capture grid (section 2)'],
  [/\s*\((?:setGrid|setInit|setOptions|setPhotoSize|setRenderImage|addImage|setAutomatic)\)/g, ''],
  // the render's larger copies of the photos
  [/\bthe larger copy of '([^']+)'/g, 'the full-size version of “$1”'],
  [/\brender cop(?:y|ies)\b/g, 'full-size version'],
  // the split over workers
  [/\ba helper worker could not start: [^.;]*/g, 'a helper of the stitcher could not start: set Stitch → Options → Workers to 1, or reload the page'],
  [/\ba helper worker of the split alignment failed \(out of memory\?\); try Options → Workers: 1/g, 'a helper of the stitcher stopped (out of memory?): set Stitch → Options → Workers to 1 and try again'],
  [/\bthe split alignment has more pairs than its shared buffer holds; use one worker/g, 'these photos overlap in too many pairs to share the work: set Stitch → Options → Workers to 1'],
  [/\banother worker of the split alignment stopped responding/g, 'a helper of the stitcher stopped responding: set Stitch → Options → Workers to 1, or reload the page'],
  [/\bworker (\d+) of (\d+) does not exist; use 0 ≤ index < count/g, 'the stitcher’s helpers were set up wrongly: set Stitch → Options → Workers to 1'],
  [/\bthe output buffer has \d+ bytes; a (\d+)×(\d+) mosaic needs \d+/g, 'the $1×$2 mosaic could not be made: choose another Mosaic width under Options'],
];

/** `msg` with the stitcher's own jargon replaced by the page's words; the first letter capitalised. */
export function plainWords(msg) {
  let s = String(msg ?? '');
  for (const [re, to] of RULES) s = s.replace(re, to);
  return s ? s[0].toUpperCase() + s.slice(1) : s;
}

/** Why automatic placement left a photo out, as the core says it → the page's words. */
const LEFT_OUT = [
  [/^too small to find features in/, 'it is too small to compare with the others'],
  [/^too little (texture|detail)/, 'it has too little detail to match (plain sky, haze or blur?)'],
  [/^no other photo shares/, 'it overlaps none of the other photos (taken somewhere else?)'],
  [/fit no camera turning about one point/, 'what it shares with the others does not fit a camera turned about one spot (taken from elsewhere, or mostly things that moved)'],
  [/disagree with where the other photos were placed/, 'it matches the others in a way that contradicts where they were placed'],
  [/do not connect to the largest group/, 'it belongs to a small group of photos that overlaps none of the rest'],
];

/**
 * `reason` (a cameras.json "unplaced_reason") in a photographer's words; `names` (the photos in
 * cameras.json order) replace the core's photo numbers where the reason is kept as it is.
 */
export function leftOutWords(reason, names = []) {
  const r = String(reason ?? '');
  for (const [re, to] of LEFT_OUT) if (re.test(r)) return to;
  return r.replace(/\bphotos? (\d+)/g, (m, i) => (names[Number(i)] ? `“${names[Number(i)]}”` : m)) || 'it matches none of the placed photos';
}
