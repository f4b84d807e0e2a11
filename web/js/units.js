// Model or full-scale units for a scale model (Cybership II, λ = 70): the operator's readouts, thruster cards
// and trends show Froude-scaled full-scale equivalents when the header's switch says so. Froude similarity
// (docs/theory/vessel-and-environment.md §5): length ×λ, speed ×√λ, time ×√λ, rate and shaft speed ×1/√λ,
// force ×λ³, moment ×λ⁴, power ×λ^3.5, energy ×λ⁴, angles ×1; the same water density at both scales, as the
// A/B page and the debrief (docs/decisions.md). A full-scale vessel (scale 1) has nothing to switch.

const EXPONENT = {       // quantity -> the power of λ it scales with
  length: 1, speed: 0.5, time: 0.5, rate: -0.5, shaft: -0.5, force: 3, moment: 4, power: 3.5, energy: 4, angle: 0,
};

// The factor a model-scale `quantity` is multiplied by at scale λ (pure: the unit-tested part).
export function froude(quantity, lambda) {
  const e = EXPONENT[quantity];
  if (e === undefined) throw new Error(`froude: unknown quantity ${quantity} (allowed: ${Object.keys(EXPONENT).join(', ')})`);
  if (!(lambda >= 1)) throw new Error(`froude: λ must be ≥ 1, got ${lambda}`);
  return lambda ** e;
}

// The present choice: shown at full scale (λ of the model) or as simulated (1).
let lambda = 1;          // the vessel's scale factor (1 until a model's vessel is known)
let full = false;
const listeners = new Set();
try { full = localStorage.getItem('dp.units') === 'full'; } catch { /* private mode */ }

export function isModel() { return lambda > 1; }
export function showsFull() { return full && lambda > 1; }
// The factor the page multiplies a simulated `quantity` by for display now (1: shown as simulated).
export function factor(quantity) { return showsFull() ? froude(quantity, lambda) : 1; }

export function onUnits(fn) { listeners.add(fn); }
function changed() { for (const fn of listeners) fn(showsFull()); }

export function setVesselScale(scale) {
  if (scale === lambda) return;
  lambda = scale > 1 ? scale : 1;
  changed();
}

export function setFull(on) {
  full = Boolean(on);
  try { localStorage.setItem('dp.units', full ? 'full' : 'model'); } catch { /* private mode */ }
  changed();
}

// The header's switch (operator page): hidden for a full-scale vessel.
export function bindUnitsSwitch(root) {
  if (!root) return;
  const render = () => {
    root.hidden = !isModel();
    for (const b of root.querySelectorAll('button')) b.setAttribute('aria-pressed', String((b.dataset.units === 'full') === showsFull()));
    root.title = `Froude scaling, λ = ${lambda}: length ×λ, speed and time ×√λ, force ×λ³, power ×λ^3.5, energy ×λ⁴`;
  };
  for (const b of root.querySelectorAll('button')) b.addEventListener('click', () => setFull(b.dataset.units === 'full'));
  onUnits(render);
  render();
}
