// The tool's state (one object; the server is the truth) and the small helpers every module uses.

import { Api } from "./api.js";

export const $ = (id) => document.getElementById(id);

export const state = {
  rec: null, // GET /api/recording
  jointLabels: [], // the server's joint_names, as shown ("left shoulder")
  jointSides: [], // "left", "right" or null per joint (draw.js jointSides)
  frame: 0,
  image: null,
  frames: new Map(), // frame -> Map(track_id -> row), the rows loaded so far
  blocks: new Map(), // block number -> Promise of its rows
  images: new Map(), // frame -> ImageBitmap (oldest first)
  imageLoads: new Map(), // frame -> Promise<ImageBitmap>
  queued: new Set(), // "frame:track" with a save queued but not started
  writing: new Map(), // "frame:track" -> number of writes not finished
  selected: null, // track id
  mode: "edit", // or "skeleton"
  joint: 0, // skeleton mode: index of the joint to place next
  view: { scale: 1, x: 0, y: 0, fitted: true },
  drag: null,
  pointer: null, // last pointer position, image pixels
  playing: false,
  goToken: 0,
  tracks: [],
  nextTrackId: 0,
  trackRows: [], // rows of the selected track, for the timeline
  frameTimes: [], // ms from a frame change until it is drawn
};

export const key = (frame, track) => `${frame}:${track}`;
export const round2 = (v) => Math.round(v * 100) / 100;
export const clamp = (v, lo, hi) => Math.min(hi, Math.max(lo, v));

export function rowsHere() {
  return state.frames.get(state.frame) || new Map();
}

export function selectedRow() {
  return state.selected === null ? null : rowsHere().get(state.selected) || null;
}

// The rows of this frame from left to right (the order Tab and skeleton mode go through people).
export function rowsLeftToRight() {
  return [...rowsHere().values()].sort((a, b) => a.box[0] - b.box[0]);
}

// This tab's id for undo/redo (kept across reloads of the tab, not shared with other tabs).
function clientId() {
  let id = sessionStorage.getItem("detta-client");
  if (!id) {
    id = `tab-${Math.random().toString(36).slice(2, 10)}`;
    sessionStorage.setItem("detta-client", id);
  }
  return id;
}

export const api = new Api(clientId());
