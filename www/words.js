// Errors in a photographer's words: the core and the workers sometimes speak of their own
// machinery (API names, "render copies", "replicas", "split alignment"). showError() passes every
// message through plainWords(), which rewrites those phrases into what the page shows and what to
// do. A pure module (no DOM), unit-tested in tests/e2e/modules.test.mjs.

const RULES = [
  // the wasm API's names, when the core suggests a call the page makes for the user
  [/\bdescribe the capture grid \(setGrid\) or give a cameras\.json \(setInit\)/g, 'describe the capture grid (section 2) or drop a cameras.json with the photos'],
  [/\bcall setGrid or setInit first\b/g, 'describe the capture grid first'],
  [/\s*\((?:setGrid|setInit|setOptions|setPhotoSize|setRenderImage|addImage)\)/g, ''],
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
