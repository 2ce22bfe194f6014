// Types of the spheremosaic JS library: js/node.mjs in Node, js/browser.mjs in browsers (the
// package's "exports" pick one). Both take photos and options and give back the cameras and a
// render function; the cameras object is the cameras.json the native CLI writes.

/** A photo: a PNG or JPEG file's bytes, or decoded RGBA pixels. `name` (unique) is its file name. */
export type Photo =
  | { name: string; data: Uint8Array | ArrayBuffer | Blob; width?: number; height?: number }
  | { name: string; width: number; height: number; rgba: Uint8Array | Uint8ClampedArray | ArrayBuffer }
  /** Browser only: an image the browser has decoded. */
  | { name: string; bitmap: ImageBitmap; width?: number; height?: number };

/** The core's alignment options (the native CLI's flags, by their cameras.json / AlignOptions names). */
export interface CoreOptions {
  levels?: number | null;
  max_iterations?: number;
  tolerance?: number;
  band_pass?: { sigma_fine?: number; sigma_coarse?: number };
  intrinsics?: 'joint' | 'alternate' | 'fixed';
  refine_focal?: boolean;
  refine_principal_point?: boolean;
  per_photo_focal?: boolean;
  stride?: number;
  focal_sweep?: number;
  photometric?: boolean;
  vignetting?: boolean;
  huber?: number;
  refine_distortion?: 'none' | 'k1' | 'k1k2';
  /** The coarse pairwise search: the largest initial error per photo it covers, degrees (e.g. 10). */
  search_range_deg?: number;
  max_step_deg?: number;
  fov_uncertainty?: number;
  base_image?: number;
  [key: string]: unknown;
}

/** One step of the work, for a progress bar. */
export type Progress =
  | { phase: 'preparing'; index: number; count: number }
  /** Browser: the photos go to the worker, aligned at width × height (the first photo's). */
  | { phase: 'starting'; count: number; width: number; height: number }
  | {
      phase: 'aligning';
      /** 0…1, a rough share of the work done. */
      fraction: number;
      level: number;
      levels: number;
      iteration: number;
      total_iterations: number;
      objective: number;
      step_deg: number;
      focal: number;
      damping: number;
      accepted: boolean;
      terms: number;
      done: boolean;
      pass: number;
    }
  /**
   * Automatic placement (no grid, no cameras.json), one step: `stage` is what runs next
   * ('features' | 'screening' | 'matching' | 'solving'), then 'placed' with the result.
   */
  | {
      phase: 'placing';
      stage: 'features' | 'screening' | 'matching' | 'solving' | 'placed';
      /** 0…1 of the placement. */
      fraction: number;
      /** Steps of the stage done, and its steps. */
      step?: number;
      steps?: number;
      done: false;
      /** With stage 'placed': photos placed, of all; focal length (aligned pixels); field of view across the longer side. */
      placed?: number;
      photos?: number;
      focal?: number;
      hfov_deg?: number;
    }
  | {
      phase: 'rendering'; width: number; height: number;
      /** Browser, covered renders: the estimate before it starts (bytes of the render, not the photos) and, when the width was reduced to fit the device, the photos' own. */
      covered?: { left: number; top: number; width: number; height: number } | null;
      bytes?: number;
      nativeWidth?: number;
      /** Browser, covered renders: the fraction of the bands done (0–1), as they end. */
      fraction?: number;
    };

/**
 * A frame of the live preview: the mosaic at the cameras of the moment, width × height RGBA
 * (equirectangular, feather, transparent where no photo covers).
 */
export interface PreviewFrame extends Image {
  phase: 'preview';
  /** 'start': the starting cameras (before the first step); 'search': after the coarse search;
   *  'level': a new pyramid level or pass began; 'update': a throttled one; 'final': the result. */
  stage: 'start' | 'search' | 'level' | 'update' | 'final';
  /** 0, 1, … in order. */
  index: number;
  level: number | null;
  levels: number | null;
  pass: number | null;
  iteration: number;
  /** What rendering this frame took, ms. */
  render_ms: number;
}

/** Where the photos disagree at the final cameras (moving things, parallax, misalignment). */
export interface SeamLines {
  width: number;
  height: number;
  /** Row-major width × height: 1 where multi-band blending switches from one photo to another, else 0. */
  lines: Uint8Array;
  ms: number;
}

export interface Disagreement {
  width: number;
  height: number;
  /** Row-major width × height, band-passed luminance difference in 8-bit levels; NaN where fewer than two photos overlap. */
  values: Float32Array;
  /** Robust RMS of the finite values: what agreement looks like in this set. */
  typical: number;
  ms: number;
}

/** The alignment's verdict (cameras.json "verdict", when the core writes one). */
export interface Verdict {
  status: 'good' | 'doubtful' | 'failed';
  reasons: { code: string; message: string; photos?: string[]; pairs?: [string, string][] | [number, number][]; [key: string]: unknown }[];
  /** What to know that does not put the panorama in doubt (a photo of another scene, left out); same shape. */
  notes?: { code: string; message: string; photos?: string[]; pairs?: [string, string][] | [number, number][]; [key: string]: unknown }[];
}

export interface AlignOptions {
  /** Capture grid, the CLI's --grid: "PITCH:COUNT[:YAW0[:STEP]],...", photos numbered row by row. */
  grid?: string;
  /** Field of view across a photo's longer side, degrees (with `grid`; a hint otherwise). */
  hfov?: number;
  /** Start from a cameras.json (text or object) instead of a grid. */
  init?: string | Cameras;
  /**
   * The lens's projection (the CLI's --lens; default rectilinear) for the grid and the automatic
   * placement; a cameras.json given as `init` carries its own (docs/lenses.md).
   */
  lens?: 'rectilinear' | 'fisheye' | 'equidistant' | 'equisolid' | 'stereographic' | 'orthographic';
  /**
   * Neither `grid` nor `init`: the photos place themselves (any order, any sizes; photos that
   * match none are left out, named in `notes` and cameras.json). Photo 0's focal length in its
   * own pixels (from EXIF) narrows the search; in Node the files' EXIF is read by itself.
   */
  focalPx?: number;
  options?: CoreOptions;
  onProgress?: (p: Progress) => void;
  /** The live preview: frames while the optimiser converges (asked for by giving this). */
  onPreview?: (frame: PreviewFrame) => void;
  /** Live preview settings: width (default 256), intervalMs between throttled updates (1000), budget (0.03: the share of the time previews may take). */
  preview?: { width?: number; intervalMs?: number; budget?: number };
  signal?: AbortSignal;
  /**
   * Align copies at most this many pixels on their longer side (area-filtered; cameras stay in
   * the photos' pixels, and the render uses the photos). Browser: default 1024. Node: photos
   * given as file bytes only; default 'full' (the files' own pixels).
   */
  alignMaxSide?: number | 'full';
  /** Browser only: split the alignment over this many Web Workers ('auto': 2 on multi-core devices). */
  workers?: number | 'auto';
  /**
   * After the alignment, turn the whole set (heading and horizon only: how the photos fit does
   * not change) to agree with these cameras' rotations, matched by photo name — e.g. a phone's
   * sensor at capture. Rotations far from the others' consensus (a compass jump) are left out.
   */
  orientLike?: string | object;
}

export interface RenderOptions {
  /** Pixels (default 4096 in Node, 'auto' in the browser), 'auto' (2π·f, 512–8192) or 'native' (2π·f). */
  width?: number | 'auto' | 'native';
  projection?: 'equirect' | 'cylindrical' | 'cubemap';
  /** Default: multi-band while it fits in memory (Node), feather (browser). */
  blend?: 'multiband' | 'feather';
  /** Compensate the exposure and vignetting the alignment found (default true). */
  exposure?: boolean;
  level?: boolean;
  yaw?: number;
  pitch?: number;
  roll?: number;
  /** Only this window [x, y, w, h] of the mosaic (feather). */
  region?: [number, number, number, number];
  /** Only a window centred on the seam of photos i and j: [i, j] or [i, j, size]. */
  seam?: [number, number] | [number, number, number];
  /**
   * Only the part of the equirectangular mosaic the photos cover (as the CLI's JPEG), rendered
   * band by band beyond 8192×4096, so the photos' own detail fits in memory; the result's `crop`
   * places it on the sphere. The browser's 'auto' width is then 2π·f unclamped (reduced, with a
   * note, where the estimate exceeds the device's memory).
   */
  covered?: boolean;
  /**
   * Node, with `covered`: the part encoded as the CLI's JPEG (quality 92, GPano XMP) inside the
   * core, returned as `jpeg` (no `rgba`), so its pixels are never copied out and back;
   * `encodeImage(mosaic, 'jpg')` then returns those bytes.
   */
  jpeg?: boolean;
  /**
   * Abort stops the render. Node: with a signal the render runs in a worker thread (the photos
   * decoded again there; the alignment keeps the photos given to align() for it), which an abort
   * ends at once; browsers: the worker is replaced.
   */
  signal?: AbortSignal;
}

/** Where a covered render sits on its sphere (the GPano fields): the sphere fullWidth × fullHeight. */
export interface Crop {
  fullWidth: number;
  fullHeight: number;
  left: number;
  top: number;
  width: number;
  height: number;
}

export interface Image {
  width: number;
  height: number;
  rgba: Uint8Array;
}

export interface Mosaic extends Image {
  /** With `{covered: true, jpeg: true}` (Node): the file's bytes. */
  jpeg?: Uint8Array;
  projection: 'equirect' | 'cylindrical' | 'cubemap';
  blend: 'multiband' | 'feather';
  notes: string[];
  levelledDeg: number | null;
  /** A cube map's six faces (front, right, back, left, up, down). */
  faces?: (Image & { name: string })[];
  /** With `covered`: where this image sits on the sphere. */
  crop?: Crop;
  /** Browser: what the render took, ms, and the wasm module's memory after it, bytes. */
  render_ms?: number;
  wasmBytes?: number | null;
}

/** cameras.json: shared intrinsics, one entry per photo (q maps a world ray to the camera's), the report. */
export interface Cameras {
  intrinsics: { f: number; cx: number; cy: number; k1?: number; k2?: number };
  images: { name: string; width: number; height: number; q: [number, number, number, number]; f?: number; placed?: boolean; unplaced_reason?: string; weakly_constrained?: boolean; rotation_sigma_deg?: number | null; [key: string]: unknown }[];
  focal_sigma_px?: number | null;
  /** Photos first left out that a search of the whole sphere placed again, by name. */
  relocated?: string[];
  /** Plain photos (sky with no detail) placed by their brightness alone, approximately, by name. */
  placed_by_shading?: string[];
  verdict?: Verdict;
  adjacency?: [number, number][];
  [key: string]: unknown;
}

export interface Alignment {
  cameras: Cameras;
  /** The cameras.json text, exactly as the native CLI writes it. */
  camerasJson: string;
  /** What the user should know, in plain words (photos left out, weak constraints, loops). */
  notes: string[];
  steps: number;
  /** With `orientLike`: how the set was turned (photo names used and left out, degrees); else null. */
  orientation?: { used: string[]; left_out: string[]; rms_deg: number; max_deg: number; turn_deg: number } | null;
  /** Node, automatic start: the last placement report (stage 'placed', placed, photos, focal, hfov_deg); else null. */
  placement?: Extract<Progress, { phase: 'placing' }> | null;
  render(options?: RenderOptions): Promise<Mosaic>;
  /** Where the photos disagree at the final cameras, width × width/2 (default 512). */
  disagreement(width?: number): Promise<Disagreement>;
  /** Where multi-band blending switches photos, width × width/2 (default 1024), in the frame of `disagreement`. */
  seams(width?: number, mode?: 'optimal' | 'nearest'): Promise<SeamLines>;
  /** Frees the photos and the alignment (render, disagreement and seams then reject, saying so). */
  close(): void;
}

/** Aligns the photos; rejects with a plain-words Error (an AbortError when `signal` aborts). */
export function align(photos: Photo[], options?: AlignOptions): Promise<Alignment>;

/**
 * Node: photos from files, or one folder's PNG/JPEG files in name order (or those `names` lists,
 * each a path that stays inside the folder). Regular files only (a FIFO, device or folder is
 * refused at once), at most 1 GiB each, as the native CLI.
 */
export function readPhotos(paths: string | string[], names?: string[]): Promise<{ name: string; data: Uint8Array }[]>;
/**
 * Node: writes `bytes` whole or not at all (a new file beside `path`, created exclusively, fsynced,
 * renamed over it); a `path` that is a device, FIFO, symlink or folder is refused.
 */
export function writeOutput(path: string, bytes: Uint8Array | string): Promise<void>;
/** Node: checks before any work that `path` can be written (with `image`: ends in .png/.jpg/.jpeg). */
export function checkOutput(path: string, options?: { image?: boolean }): Promise<void>;
/** Node: decodes a PNG or JPEG (upright by EXIF) as the native CLI does. */
export function decodeImage(data: Uint8Array | ArrayBuffer, name?: string): Promise<Image & { name: string }>;
/** Node: PNG or JPEG bytes; a 2:1 equirectangular mosaic as JPEG is cropped and carries GPano XMP. */
export function encodeImage(img: Image & { projection?: string }, format?: 'png' | 'jpg' | 'jpeg', options?: { gpano?: boolean }): Promise<Uint8Array>;
/** Node: renders given cameras (a cameras.json) from its photos, as `spheremosaic render`. */
export function renderCameras(cameras: string | Cameras, photos: Photo[], options?: RenderOptions): Promise<Mosaic>;
export function version(): Promise<string>;
