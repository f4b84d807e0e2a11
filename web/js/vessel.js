// Cybership II geometry for drawing (config/vessels/cybership2.toml): L_OA 1.255 m, B 0.29 m,
// stern propellers at x = -0.54 m, y = ±0.075 m, bow tunnel at x = 0.466 m; rudder limit ±45°.
export const LENGTH = 1.255;
export const BEAM = 0.29;
export const MAINS = [[-0.54, -0.075], [-0.54, 0.075]];
export const BOW_X = 0.466;
export const DELTA_MAX_DEG = 45;

// Hull outline in body axes (x forward, y starboard) [m]: square transom, parallel body, bow taper.
export function outline() {
  const L = LENGTH / 2;
  const B = BEAM / 2;
  const pts = [[-L, -B * 0.82], [-L + 0.04, -B], [0.12, -B]];
  const n = 8;
  for (let i = 1; i <= n; i++) {
    const s = i / n;                       // 0 at the shoulder, 1 at the stem
    pts.push([0.12 + (L - 0.12) * s, -B * Math.sqrt(1 - s * s)]);
  }
  const port = pts.slice();
  const stbd = port.slice(0, -1).reverse().map(([x, y]) => [x, -y]);
  return port.concat(stbd);
}
