// The annotation tool's browser side, wired together: frames, boxes per track, head yaw, the joints, keyframes,
// undo/redo. Modules: state.js (the state), cache.js (the frame cache), view.js (the frame, the view, drawing,
// render()), edits.js (every change), panel.js (panel, dialogs, overlays), input.js (pointer and keyboard),
// draw.js (drawing one person), api.js (the REST client).

import { describeError } from "./api.js";
import { refreshTracks } from "./cache.js";
import {
  changeId, copyPrevious, deleteSelectedBox, deleteTrack, interpolateSelected, mergeInto, prefill, split, startSkeleton,
  toggleKeyframe,
} from "./edits.js";
import { jointSides } from "./draw.js";
import { onContextMenu, onKey, onPointerDown, onPointerMove, onPointerUp, onWheel } from "./input.js";
import { closeDialog, toast, toggleOverlay } from "./panel.js";
import { $, api, state } from "./state.js";
import { canvas, draw, drawTimeline, fit, goTo, imageToClient, scheduleDraw, timeline, togglePlay } from "./view.js";

function wire() {
  canvas.addEventListener("pointerdown", onPointerDown);
  canvas.addEventListener("pointermove", onPointerMove);
  canvas.addEventListener("pointerup", onPointerUp);
  canvas.addEventListener("pointercancel", onPointerUp);
  canvas.addEventListener("contextmenu", onContextMenu);
  canvas.addEventListener("wheel", onWheel, { passive: false });
  canvas.addEventListener("pointerleave", () => {
    if (state.mode === "skeleton") scheduleDraw();
  });
  window.addEventListener("keydown", onKey);
  $("slider").addEventListener("input", (event) => goTo(Number(event.target.value)));
  $("play-button").addEventListener("click", togglePlay);
  $("help-button").addEventListener("click", () => toggleOverlay("help"));
  $("progress-button").addEventListener("click", () => toggleOverlay("progress"));
  $("prefill-button").addEventListener("click", prefill);
  for (const overlay of ["help", "progress"]) {
    $(overlay).addEventListener("click", (event) => {
      if (event.target === $(overlay)) $(overlay).classList.add("hidden");
    });
  }
  $("dialog-form").addEventListener("submit", (event) => {
    event.preventDefault();
    closeDialog(new FormData($("dialog-form")));
  });
  $("dialog-cancel").addEventListener("click", () => closeDialog(null));
  timeline.addEventListener("click", (event) => {
    const rect = timeline.getBoundingClientRect();
    goTo(Math.floor(((event.clientX - rect.left) / rect.width) * state.rec.frames));
  });
  const actions = {
    "change-id": changeId, split, merge: mergeInto, skeleton: () => startSkeleton(), keyframe: toggleKeyframe,
    "copy-previous": copyPrevious, "delete-box": deleteSelectedBox, "delete-track": deleteTrack,
  };
  for (const button of document.querySelectorAll("#track-actions button[data-action]")) {
    button.addEventListener("click", () => actions[button.dataset.action]());
  }
  new ResizeObserver(() => {
    if (state.rec && state.view.fitted) fit();
    else draw();
    drawTimeline();
  }).observe($("viewer"));
  api.onPendingChange = (pending) => {
    $("save-state").textContent = pending ? `saving ${pending}…` : "saved";
    $("save-state").classList.toggle("saving", pending > 0);
  };
  window.addEventListener("beforeunload", (event) => {
    if (api.pending) event.preventDefault();
  });
}

async function start() {
  wire();
  const result = await api.get("/api/recording");
  if (result.status !== 200) {
    toast(`Cannot load the recording: ${describeError(result)}`, "error");
    return;
  }
  state.rec = result.data;
  state.jointLabels = result.data.joint_names.map((name) => name.replaceAll("_", " "));
  state.jointSides = jointSides(result.data.joint_names);
  state.nextTrackId = result.data.annotated.next_track_id;
  document.title = `${state.rec.name} · DetTA annotator`;
  $("title").textContent = state.rec.name;
  $("slider").max = String(state.rec.frames - 1);
  $("prefill-button").classList.toggle("hidden", !state.rec.prefill_sources.length);
  const names = { linear: "Interpolate linear (L)", gh: "Interpolate g-h (G)" };
  for (const method of state.rec.interpolation_methods) {
    const button = document.createElement("button");
    button.textContent = names[method] || `Interpolate ${method}`;
    button.title = "fill the frames between this track's keyframes";
    button.addEventListener("click", () => interpolateSelected(method));
    $("interpolate-buttons").append(button);
  }
  fit();
  refreshTracks();
  const match = /frame=(\d+)/.exec(location.hash);
  await goTo(match ? Number(match[1]) : 0);
  fit();
}

// What tests and `detta bench annotator` drive.
window.annotator = { state, goTo, imageToClient, idle: () => api.idle(), frameTimes: state.frameTimes };
start();
