// Geometry and drawing of the annotations, in image pixels (the caller sets the canvas transform).
// Conventions are the project's: boxes [x, y, w, h]; head yaw in degrees, 0 = looking at the camera,
// +90 = towards the image's right, 180 = away; joints [x, y, v] with v 0 = not labelled, 1 = occluded, 2 = visible.

// Joint colours by side (the person's own left and right), whatever the track's colour; head and neck take the
// track's. Bones keep the track's colour.
export const SIDE_COLORS = { left: "#3399ff", right: "#ff6633" };

// "left", "right" or null for each joint name of the server's joint_names ("left_shoulder" → "left").
export function jointSides(names) {
  return names.map((name) => (name.startsWith("left") ? "left" : name.startsWith("right") ? "right" : null));
}

// A bright, stable colour per track id (golden-ratio hue steps, as detta_studio.recording.annotations does).
export function trackColor(id, alpha = 1) {
  const hue = ((id * 0.618033988749895) % 1) * 360;
  return `hsla(${hue.toFixed(1)}, 100%, 62%, ${alpha})`;
}

// Where a person's head arrow starts (the labelled head joint, else near the top of the box) and how long it is.
export function headAnchor(row) {
  const [x, y, w, h] = row.box;
  const head = row.joints && row.joints[0];
  const origin = head && head[2] > 0 ? [head[0], head[1]] : [x + w / 2, y + 0.1 * h];
  return { origin, length: Math.max(12, 0.6 * w) };
}

// The arrow of a yaw as every viewer of the project draws it (seen from slightly above):
// 0 points down (towards the viewer), +90 right, 180 up, foreshortened to half length vertically.
export function yawVector(yawDeg, length) {
  const yaw = (yawDeg * Math.PI) / 180;
  return [Math.sin(yaw) * length, 0.5 * Math.cos(yaw) * length];
}

// The yaw (degrees, (-180, 180]) an arrow from ``origin`` to ``point`` shows: the inverse of yawVector.
export function yawFromPoint(origin, point) {
  const dx = point[0] - origin[0];
  const dy = point[1] - origin[1];
  let yaw = (Math.atan2(dx, 2 * dy) * 180) / Math.PI;
  if (yaw <= -180) yaw += 360;
  return Math.round(yaw * 10) / 10;
}

export function arrowTip(row) {
  const { origin, length } = headAnchor(row);
  const v = yawVector(row.head_yaw_deg, length);
  return [origin[0] + v[0], origin[1] + v[1]];
}

// An arrow in ``color`` over a dark outline ``halo`` wider (so it stands out over a bone of the same colour: at yaw 0
// it runs along the head-neck bone).
function arrow(ctx, from, to, width, halo, color) {
  const dx = to[0] - from[0];
  const dy = to[1] - from[1];
  const size = Math.max(4, 0.3 * Math.hypot(dx, dy));
  const angle = Math.atan2(dy, dx);
  ctx.beginPath();
  ctx.moveTo(from[0], from[1]);
  ctx.lineTo(to[0], to[1]);
  for (const side of [-0.45, 0.45]) {
    ctx.moveTo(to[0], to[1]);
    ctx.lineTo(to[0] - size * Math.cos(angle + side), to[1] - size * Math.sin(angle + side));
  }
  ctx.lineCap = "round";
  ctx.strokeStyle = "rgba(0, 0, 0, 0.85)";
  ctx.lineWidth = width + halo;
  ctx.stroke();
  ctx.strokeStyle = color;
  ctx.lineWidth = width;
  ctx.stroke();
  ctx.lineCap = "butt";
}

// Draws one row: box, label, skeleton, then the head arrow on top. ``px`` is the size of a screen pixel in image
// pixels (so lines keep their width when zoomed); ``edges`` the skeleton's joint pairs; ``sides`` each joint's side
// (jointSides); ``labels`` the joint names to write beside the joints (null = none).
export function drawRow(ctx, row, { selected, px, edges, sides, labels }) {
  const color = trackColor(row.track_id);
  const [x, y, w, h] = row.box;
  ctx.strokeStyle = color;
  ctx.fillStyle = color;
  ctx.lineWidth = (selected ? 3 : 1.6) * px;
  ctx.setLineDash(row.keyframe ? [] : [6 * px, 4 * px]);
  ctx.strokeRect(x, y, w, h);
  ctx.setLineDash([]);
  const label = `${row.track_id}${row.keyframe ? "" : " ·"}${row.ignore ? " ignore" : ""}`;
  ctx.font = `${13 * px}px system-ui, sans-serif`;
  const textWidth = ctx.measureText(label).width;
  ctx.fillStyle = "rgba(0, 0, 0, 0.6)";
  ctx.fillRect(x, y - 16 * px, textWidth + 8 * px, 16 * px);
  ctx.fillStyle = color;
  ctx.fillText(label, x + 4 * px, y - 4 * px);
  if (selected) {
    for (const [hx, hy] of handles(row.box)) ctx.fillRect(hx - 3.5 * px, hy - 3.5 * px, 7 * px, 7 * px);
  }
  if (row.joints) drawSkeleton(ctx, row, { px, edges, color, sides, labels });
  const { origin } = headAnchor(row);
  if (row.head_yaw_deg !== null && row.head_yaw_deg !== undefined) {
    arrow(ctx, origin, arrowTip(row), (selected ? 3 : 2.5) * px, 3 * px, color);
  }
  if (selected) {
    ctx.beginPath();
    ctx.arc(origin[0], origin[1], 5 * px, 0, 2 * Math.PI);
    ctx.strokeStyle = "#fff";
    ctx.lineWidth = 1.5 * px;
    ctx.stroke();
  }
}

function drawSkeleton(ctx, row, { px, edges, color, sides, labels }) {
  const joints = row.joints;
  ctx.strokeStyle = color;
  for (const [a, b] of edges) {
    if (joints[a][2] === 0 || joints[b][2] === 0) continue;
    ctx.lineWidth = 2 * px;
    ctx.setLineDash(joints[a][2] === 1 || joints[b][2] === 1 ? [4 * px, 3 * px] : []);
    ctx.beginPath();
    ctx.moveTo(joints[a][0], joints[a][1]);
    ctx.lineTo(joints[b][0], joints[b][1]);
    ctx.stroke();
  }
  ctx.setLineDash([]);
  joints.forEach(([jx, jy, v], index) => {
    if (v === 0) return;
    ctx.beginPath();
    ctx.arc(jx, jy, 4 * px, 0, 2 * Math.PI);
    const jointColor = SIDE_COLORS[sides[index]] || color;
    if (v === 2) {
      ctx.fillStyle = jointColor;
      ctx.fill();
    }
    ctx.strokeStyle = v === 2 ? "#000" : jointColor;
    ctx.lineWidth = 1.5 * px;
    ctx.stroke();
    if (labels) {
      ctx.fillStyle = "#fff";
      ctx.font = `${10 * px}px system-ui, sans-serif`;
      ctx.fillText(labels[index], jx + 6 * px, jy - 4 * px);
    }
  });
}

// The 8 resize handles of a box: corners and edge midpoints, named by compass direction.
export const HANDLE_NAMES = ["nw", "n", "ne", "e", "se", "s", "sw", "w"];
export function handles([x, y, w, h]) {
  return [[x, y], [x + w / 2, y], [x + w, y], [x + w, y + h / 2], [x + w, y + h], [x + w / 2, y + h], [x, y + h], [x, y + h / 2]];
}

// The box after dragging handle ``name`` to ``point`` (edges that cross swap; at least 2 px).
export function resizeBox(box, name, point) {
  let [x1, y1] = [box[0], box[1]];
  let [x2, y2] = [box[0] + box[2], box[1] + box[3]];
  if (name.includes("w")) x1 = point[0];
  if (name.includes("e")) x2 = point[0];
  if (name.includes("n")) y1 = point[1];
  if (name.includes("s")) y2 = point[1];
  const [left, right] = [Math.min(x1, x2), Math.max(x1, x2)];
  const [top, bottom] = [Math.min(y1, y2), Math.max(y1, y2)];
  return [left, top, Math.max(2, right - left), Math.max(2, bottom - top)];
}

export function inside([x, y, w, h], [px, py]) {
  return px >= x && px <= x + w && py >= y && py <= y + h;
}

export function distance(a, b) {
  return Math.hypot(a[0] - b[0], a[1] - b[1]);
}
