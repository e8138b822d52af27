// Input: what the pointer is over (hit testing), pointer drags (draw, move, resize, turn the head, move a joint,
// pan), the wheel, and the keyboard.

import { HANDLE_NAMES, arrowTip, distance, handles, headAnchor, inside, resizeBox, yawFromPoint } from "./draw.js";
import {
  changeId, copyPrevious, cycleSelection, deleteSelectedBox, deleteTrack, interpolateSelected, mergeInto, newTrackId,
  placeJoint, redo, save, select, setYaw, split, startSkeleton, stopSkeleton, toggleIgnore, toggleKeyframe,
  toggleOccluded, undo,
} from "./edits.js";
import { closeDialog, closeOverlays, overlayOpen, toggleOverlay, updateMode } from "./panel.js";
import { $, clamp, round2, rowsHere, selectedRow, state } from "./state.js";
import { canvas, fit, goTo, render, scheduleDraw, toImage, togglePlay, zoom } from "./view.js";

const YAW_KEYS = { 2: 0, 3: 45, 6: 90, 9: 135, 8: 180, 7: -135, 4: -90, 1: -45 }; // keypad layout, degrees

// -- hit testing -----------------------------------------------------------------------------------------------------
// The labelled joint within 8 screen px of ``point`` (the selected person's first): {row, index} or null.
export function jointAt(point) {
  const tolerance = 8 / state.view.scale;
  const rows = [...rowsHere().values()].sort((a, b) => (b.track_id === state.selected) - (a.track_id === state.selected));
  for (const row of rows) {
    if (!row.joints) continue;
    const index = row.joints.findIndex((j) => j[2] > 0 && distance(j, point) <= tolerance);
    if (index >= 0) return { row, index };
  }
  return null;
}

// What a press at ``point`` grabs: a joint, a head arrow, a resize handle, a box to move, or nothing (draw).
function hitTest(point) {
  const tolerance = 8 / state.view.scale;
  const joint = jointAt(point);
  if (joint) return { kind: "joint", ...joint };
  const row = selectedRow();
  if (row) {
    const { origin } = headAnchor(row);
    const onArrow = row.head_yaw_deg !== null && distance(arrowTip(row), point) <= tolerance * 1.3;
    if (onArrow || distance(origin, point) <= tolerance) return { kind: "yaw", row };
    const handle = handles(row.box).findIndex((h) => distance(h, point) <= tolerance);
    if (handle >= 0) return { kind: "resize", row, handle: HANDLE_NAMES[handle] };
  }
  const tip = [...rowsHere().values()].find((r) => r.head_yaw_deg !== null && distance(arrowTip(r), point) <= tolerance);
  if (tip) return { kind: "yaw", row: tip }; // any person's arrow turns, selected or not
  const under = [...rowsHere().values()].filter((r) => inside(r.box, point)).sort((a, b) => a.box[2] * a.box[3] - b.box[2] * b.box[3]);
  if (under.length) return { kind: "move", row: under[0] };
  return { kind: "draw" };
}

// -- pointer ---------------------------------------------------------------------------------------------------------
export function onPointerDown(event) {
  if (!state.rec || !state.image) return;
  const point = toImage(event);
  state.pointer = point;
  if (event.button === 1 || (event.button === 0 && event.shiftKey)) {
    event.preventDefault();
    canvas.setPointerCapture(event.pointerId);
    state.drag = { kind: "pan", start: [event.clientX, event.clientY], view: { ...state.view } };
    return;
  }
  if (event.button !== 0) return;
  if (state.mode === "skeleton") {
    placeJoint(point, 2);
    return;
  }
  canvas.setPointerCapture(event.pointerId);
  const hit = hitTest(point);
  if (hit.row) select(hit.row.track_id);
  state.drag = { ...hit, start: point, box: hit.row ? [...hit.row.box] : null, changed: false };
  if (hit.kind === "draw") state.drag.created = null;
}

export function onPointerMove(event) {
  if (!state.rec) return;
  const point = toImage(event);
  state.pointer = point;
  const drag = state.drag;
  if (!drag) {
    if (state.mode === "skeleton") scheduleDraw();
    return;
  }
  if (drag.kind === "pan") {
    state.view = { ...drag.view, x: drag.view.x + event.clientX - drag.start[0], y: drag.view.y + event.clientY - drag.start[1], fitted: false };
    scheduleDraw();
    return;
  }
  const { width, height } = state.rec;
  const moved = distance(point, drag.start) * state.view.scale > 3;
  if (drag.kind === "draw") {
    if (!moved && !drag.created) return;
    const [x1, y1] = [clamp(drag.start[0], 0, width), clamp(drag.start[1], 0, height)];
    const [x2, y2] = [clamp(point[0], 0, width), clamp(point[1], 0, height)];
    const box = [Math.min(x1, x2), Math.min(y1, y2), Math.max(1, Math.abs(x2 - x1)), Math.max(1, Math.abs(y2 - y1))];
    if (!drag.created) {
      const track = state.selected !== null && !rowsHere().has(state.selected) ? state.selected : newTrackId();
      drag.created = { frame: state.frame, track_id: track, box, head_yaw_deg: null, joints: null, ignore: false,
                       keyframe: true, source: "manual", version: null };
      if (!state.frames.has(state.frame)) state.frames.set(state.frame, new Map());
      rowsHere().set(track, drag.created);
      select(track);
    }
    drag.created.box = box;
    drag.changed = true;
  } else if (drag.kind === "move" && (moved || drag.changed)) {
    const [dx, dy] = [point[0] - drag.start[0], point[1] - drag.start[1]];
    const [x, y, w, h] = drag.box;
    drag.row.box = [clamp(x + dx, 1 - w, width - 1), clamp(y + dy, 1 - h, height - 1), w, h];
    drag.changed = true;
  } else if (drag.kind === "resize") {
    drag.row.box = resizeBox(drag.box, drag.handle, [clamp(point[0], 0, width), clamp(point[1], 0, height)]);
    drag.changed = true;
  } else if (drag.kind === "yaw" && moved) {
    drag.row.head_yaw_deg = yawFromPoint(headAnchor(drag.row).origin, point);
    drag.changed = true;
  } else if (drag.kind === "joint" && (moved || drag.changed)) {
    const joints = drag.row.joints.map((j) => [...j]);
    joints[drag.index] = [round2(clamp(point[0], 0, width)), round2(clamp(point[1], 0, height)), joints[drag.index][2]];
    drag.row.joints = joints;
    drag.changed = true;
  }
  if (drag.changed && drag.kind !== "draw") render(); // the panel shows the numbers as they change
  else scheduleDraw();
}

export function onPointerUp() {
  const drag = state.drag;
  state.drag = null;
  if (!drag || drag.kind === "pan") return;
  if (drag.kind === "draw" && !drag.created) {
    select(null);
    return;
  }
  const row = drag.created || drag.row;
  if (drag.changed && row) {
    row.keyframe = true;
    save(row);
  }
  render();
}

export function onContextMenu(event) {
  event.preventDefault();
  if (!state.rec) return;
  const point = toImage(event);
  if (state.mode === "skeleton") placeJoint(point, 1);
  else toggleOccluded(point);
}

export function onWheel(event) {
  event.preventDefault();
  zoom(Math.exp(-event.deltaY * 0.0015), event.clientX, event.clientY);
}

// -- keyboard --------------------------------------------------------------------------------------------------------
export function onKey(event) {
  if (!state.rec) return;
  if (!$("dialog").classList.contains("hidden")) {
    if (event.key === "Escape") closeDialog(null);
    return;
  }
  if (event.target instanceof HTMLInputElement && event.target.type !== "range") return;
  const k = event.key;
  const lower = k.length === 1 ? k.toLowerCase() : k;
  if (overlayOpen() && k === "Escape") {
    closeOverlays();
    return;
  }
  if (event.ctrlKey || event.metaKey) {
    if (lower === "z" && !event.shiftKey) undo();
    else if ((lower === "z" && event.shiftKey) || lower === "y") redo();
    else return;
    event.preventDefault();
    return;
  }
  const handled = handleKey(k, lower, event.shiftKey);
  if (handled) event.preventDefault();
}

// One key without Ctrl/Meta; true if it did something.
function handleKey(k, lower, shift) {
  if (state.mode === "skeleton") {
    if (k === "Escape") {
      stopSkeleton();
      return true;
    }
    if (lower === "o" || lower === "n") {
      placeJoint(lower === "o" ? state.pointer || [-1, -1] : [0, 0], lower === "o" ? 1 : 0);
      return true;
    }
    if (k === "Backspace") {
      state.joint = Math.max(0, state.joint - 1);
      updateMode();
      return true;
    }
    // Joints belong to one frame: moving to another ends skeleton mode; yaw keys and help still work.
    if (k.startsWith("Arrow") || k === "Home" || k === "End" || k === " ") stopSkeleton();
    else if (!(k in YAW_KEYS || k === "5" || k === "?")) return false;
  }
  const step = shift ? 10 : 1;
  if (k === "ArrowRight") goTo(state.frame + step);
  else if (k === "ArrowLeft") goTo(state.frame - step);
  else if (k === "Home") goTo(0);
  else if (k === "End") goTo(state.rec.frames - 1);
  else if (k === " ") togglePlay();
  else if (k === "?" || lower === "h") toggleOverlay("help");
  else if (lower === "p") toggleOverlay("progress");
  else if (lower === "f") fit();
  else if (k === "+" || k === "=") zoom(1.25);
  else if (k === "-") zoom(0.8);
  else if (k === "Tab") cycleSelection(shift ? -1 : 1);
  else if (k === "Escape") select(null);
  else if (k in YAW_KEYS) setYaw(YAW_KEYS[k]);
  else if (k === "5") setYaw(null);
  else if (lower === "k") startSkeleton();
  else if (lower === "o") toggleOccluded(state.pointer || [-1e9, -1e9]);
  else if (lower === "i") changeId();
  else if (lower === "s") split();
  else if (lower === "m") mergeInto();
  else if (lower === "c") copyPrevious();
  else if (lower === "e") toggleKeyframe();
  else if (lower === "x") toggleIgnore();
  else if (lower === "l") interpolateSelected("linear");
  else if (lower === "g") interpolateSelected("gh");
  else if ((k === "Delete" || k === "Backspace") && shift) deleteTrack();
  else if (k === "Delete" || k === "Backspace") deleteSelectedBox();
  else return false;
  return true;
}
