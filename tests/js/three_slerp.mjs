// three.js's own Quaternion.slerpFlat on the pairs read from stdin as JSON
// {"q0": [[x, y, z, w], ...], "q1": [...], "u": [...], "s": [[sx, sy, sz], ...]}; prints
// {"slerp": [[x, y, z, w], ...], "compose": [m, ...]}: each slerp result, and Matrix4.compose
// of each q0 as it is with scale s (m: the 16 elements, column-major).
import { Matrix4, Quaternion, Vector3 } from 'three';

const input = JSON.parse(await new Promise((resolve) => {
  let text = '';
  process.stdin.on('data', (chunk) => { text += chunk; });
  process.stdin.on('end', () => resolve(text));
}));
const slerp = input.q0.map((q0, i) => {
  const dst = [0, 0, 0, 0];
  Quaternion.slerpFlat(dst, 0, q0, 0, input.q1[i], 0, input.u[i]);
  return dst;
});
const compose = input.q0.map((q0, i) => {
  const q = new Quaternion(q0[0], q0[1], q0[2], q0[3]);  // not normalized: as a track sets it
  const m = new Matrix4().compose(new Vector3(0, 0, 0), q, new Vector3(...input.s[i]));
  return m.elements;
});
process.stdout.write(JSON.stringify({ slerp, compose }));
