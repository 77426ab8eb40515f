// three.js's own Quaternion.slerpFlat on the pairs read from stdin as JSON
// {"q0": [[x, y, z, w], ...], "q1": [...], "u": [...]}; prints the results as JSON.
import { Quaternion } from 'three';

const input = JSON.parse(await new Promise((resolve) => {
  let text = '';
  process.stdin.on('data', (chunk) => { text += chunk; });
  process.stdin.on('end', () => resolve(text));
}));
const out = input.q0.map((q0, i) => {
  const dst = [0, 0, 0, 0];
  Quaternion.slerpFlat(dst, 0, q0, 0, input.q1[i], 0, input.u[i]);
  return dst;
});
process.stdout.write(JSON.stringify(out));
