// The camera model as the browser needs it, the one implementation every screen imports: the
// 11-parameter DLT (docs/method.md, "Cameras and calibration"),
//   u = (L1·X + L2·Y + L3·Z + L4) / (L9·X + L10·Y + L11·Z + 1),
//   v = (L5·X + L6·Y + L7·Z + L8) / (L9·X + L10·Y + L11·Z + 1),
// world in mm, image in px of the coefficients' convention; its camera centre and optical
// axis; and the image conventions (upper-left-0/1, lower-left-0/1) against "pixel space" p,
// where image pixel (i, j) covers [i, i+1) × [j, j+1) from the upper-left corner, so the first
// pixel's centre is p = (0.5, 0.5).

/** DLT projection of a world point (mm) to (u, v) in the calibration's convention. */
export function project(L, [x, y, z]) {
  const w = L[8] * x + L[9] * y + L[10] * z + 1;
  return [(L[0] * x + L[1] * y + L[2] * z + L[3]) / w, (L[4] * x + L[5] * y + L[6] * z + L[7]) / w];
}

/**
 * Centre and optical axis from the 11 DLT coefficients: with M = [L1 L2 L3; L5 L6 L7; L9 L10 L11],
 * the centre C solves M·C = −(L4, L8, 1). The denominator w(X) = L9·X + L10·Y + L11·Z + 1 is
 * zero on the plane through C parallel to the image and grows linearly with depth; it is 1 at
 * the world origin, which a calibration puts in view, so the axis toward the scene is
 * +(L9, L10, L11). `centre` is null when M is singular.
 */
export function centreAndAxis(L) {
  const M = [[L[0], L[1], L[2]], [L[4], L[5], L[6]], [L[8], L[9], L[10]]];
  const b = [-L[3], -L[7], -1];
  const det = (m) => m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0]) + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
  const D = det(M);
  if (!Number.isFinite(D) || Math.abs(D) < 1e-300) return { centre: null };
  const centre = [0, 1, 2].map((k) => det(M.map((row, i) => row.map((x, j) => (j === k ? b[i] : x)))) / D);
  const n = Math.hypot(L[8], L[9], L[10]);
  return { centre, axis: [L[8] / n, L[9] / n, L[10] / n] };
}

/** Trial-convention (u, v) ↔ pixel space p, for an image `h` px high. */
export function convert(convention, h) {
  switch (convention) {
    case 'upper-left-0': return { toP: (u, v) => [u + 0.5, v + 0.5], fromP: (x, y) => [x - 0.5, y - 0.5] };
    case 'upper-left-1': return { toP: (u, v) => [u - 0.5, v - 0.5], fromP: (x, y) => [x + 0.5, y + 0.5] };
    case 'lower-left-0': return { toP: (u, v) => [u + 0.5, h - v - 0.5], fromP: (x, y) => [x - 0.5, h - y - 0.5] };
    case 'lower-left-1': return { toP: (u, v) => [u - 0.5, h - v + 0.5], fromP: (x, y) => [x + 0.5, h - y + 0.5] };
    default: throw new Error(`unknown image convention ${convention}`);
  }
}
