(function(){
"use strict";
const D = JSON.parse(document.getElementById('report-data').textContent);
const svg = document.getElementById('plan-svg');
if (!svg) return;
const R = D.route, T = D.traj;
// cumulative arc length of the route
const S = [0];
for (let i = 1; i < R.x.length; i++) S.push(S[i-1] + Math.hypot(R.x[i]-R.x[i-1], R.y[i]-R.y[i-1]));
const L = S[S.length-1];
function search(a, v){ let lo = 0, hi = a.length - 1; while (hi - lo > 1){ const m = (lo + hi) >> 1; if (a[m] <= v) lo = m; else hi = m; } return lo; }
function routeAt(f){
  const s = Math.min(Math.max(f, 0), 1) * L;
  if (R.x.length < 2 || L === 0) return {x: R.x[0], y: R.y[0], s: 0, i: 0};
  const i = Math.min(search(S, s), R.x.length - 2);
  const d = S[i+1] - S[i], u = d > 0 ? (s - S[i]) / d : 0;
  return {x: R.x[i] + u*(R.x[i+1]-R.x[i]), y: R.y[i] + u*(R.y[i+1]-R.y[i]), s: s, i: i};
}
const marker = document.getElementById('marker'), done = document.getElementById('route-done');
const routeSlider = document.getElementById('route-slider'), routeOut = document.getElementById('route-readout');
function setRoute(f){
  const p = routeAt(f);
  marker.setAttribute('cx', p.x); marker.setAttribute('cy', -p.y);
  let pts = [];
  for (let k = 0; k <= p.i; k++) pts.push(R.x[k] + ',' + (-R.y[k]));
  pts.push(p.x + ',' + (-p.y));
  done.setAttribute('points', pts.join(' '));
  svg.dataset.markerX = p.x.toFixed(6); svg.dataset.markerY = p.y.toFixed(6);
  svg.dataset.routeS = p.s.toFixed(6); svg.dataset.routeFraction = String(f);
  const cell = R.cell[p.i];
  routeOut.textContent = 's = ' + p.s.toFixed(2) + ' m of ' + L.toFixed(2) + ' m \u00b7 ' + R.kind[p.i] + (cell === null || cell === undefined ? '' : ' \u00b7 cell ' + cell);
}
routeSlider.addEventListener('input', () => setRoute(parseFloat(routeSlider.value)));
// driven trajectory by time
const runSlider = document.getElementById('run-slider');
function setRun(f){
  if (!T) return;
  const t0 = T.t[0], t1 = T.t[T.t.length-1], t = t0 + Math.min(Math.max(f,0),1) * (t1 - t0);
  const i = Math.min(search(T.t, t), T.t.length - 2 < 0 ? 0 : T.t.length - 2);
  const j = Math.min(i + 1, T.t.length - 1), d = T.t[j] - T.t[i], u = d > 0 ? (t - T.t[i]) / d : 0;
  const lerp = (a) => (a[i] === null || a[j] === null) ? null : a[i] + u * (a[j] - a[i]);
  const xt = lerp(T.xt), yt = lerp(T.yt), xe = lerp(T.xe), ye = lerp(T.ye);
  const mt = document.getElementById('marker-true'), me = document.getElementById('marker-est');
  if (xt !== null && mt) { mt.setAttribute('cx', xt); mt.setAttribute('cy', -yt); svg.dataset.trueX = xt.toFixed(6); svg.dataset.trueY = yt.toFixed(6); }
  if (xe !== null && me) { me.setAttribute('cx', xe); me.setAttribute('cy', -ye); svg.dataset.estX = xe.toFixed(6); svg.dataset.estY = ye.toFixed(6); }
  svg.dataset.runT = t.toFixed(4);
  const err = (xt !== null && xe !== null) ? ' \u00b7 |est - true| = ' + Math.hypot(xe-xt, ye-yt).toFixed(3) + ' m' : '';
  document.getElementById('run-readout').textContent = 't = ' + t.toFixed(1) + ' s of ' + t1.toFixed(1) + ' s' + err;
}
if (runSlider) runSlider.addEventListener('input', () => setRun(parseFloat(runSlider.value)));
// play buttons
function player(btn, slider, fn, seconds){
  if (!btn) return;
  let raf = null, last = null;
  function step(ts){
    if (last !== null){ let v = parseFloat(slider.value) + (ts - last) / 1000 / seconds; if (v >= 1){ v = 1; } slider.value = v; fn(v); if (v >= 1){ stop(); return; } }
    last = ts; raf = requestAnimationFrame(step);
  }
  function stop(){ if (raf) cancelAnimationFrame(raf); raf = null; last = null; btn.textContent = 'play'; }
  btn.addEventListener('click', () => { if (raf){ stop(); return; } if (parseFloat(slider.value) >= 1) slider.value = 0; btn.textContent = 'pause'; raf = requestAnimationFrame(step); });
}
player(document.getElementById('route-play'), routeSlider, setRoute, 12);
player(document.getElementById('run-play'), runSlider, setRun, 12);
// zoom (wheel, about the cursor) and pan (drag)
const home = svg.dataset.viewbox.split(' ').map(Number);
let vb = home.slice();
const r0 = parseFloat(marker.getAttribute('r'));
function apply(){
  svg.setAttribute('viewBox', vb.join(' '));
  const r = r0 * vb[2] / home[2];
  svg.querySelectorAll('circle.marker').forEach(c => c.setAttribute('r', r));
  svg.dataset.zoom = (home[2] / vb[2]).toFixed(4);
}
function toUser(ev){ const p = svg.createSVGPoint(); p.x = ev.clientX; p.y = ev.clientY; return p.matrixTransform(svg.getScreenCTM().inverse()); }
svg.addEventListener('wheel', (ev) => {
  ev.preventDefault();
  const k = Math.exp(Math.max(-1, Math.min(1, ev.deltaY * 0.0015)));
  const p = toUser(ev);
  vb = [p.x - (p.x - vb[0]) * k, p.y - (p.y - vb[1]) * k, vb[2] * k, vb[3] * k];
  apply();
}, {passive: false});
let drag = null;
svg.addEventListener('pointerdown', (ev) => {
  drag = {x: ev.clientX, y: ev.clientY, vb: vb.slice()};
  try { svg.setPointerCapture(ev.pointerId); } catch (e) { /* synthetic pointer */ }
  svg.classList.add('drag');
});
svg.addEventListener('pointermove', (ev) => {
  if (!drag) return;
  const rect = svg.getBoundingClientRect();
  const s = Math.max(drag.vb[2] / rect.width, drag.vb[3] / rect.height);
  vb = [drag.vb[0] - (ev.clientX - drag.x) * s, drag.vb[1] - (ev.clientY - drag.y) * s, drag.vb[2], drag.vb[3]];
  apply();
});
function endDrag(){ drag = null; svg.classList.remove('drag'); }
svg.addEventListener('pointerup', endDrag); svg.addEventListener('pointercancel', endDrag);
function reset(){ vb = home.slice(); apply(); }
svg.addEventListener('dblclick', reset);
document.getElementById('zoom-reset').addEventListener('click', reset);
// initial state, and the test hooks in the URL hash: #test-slider=0.5&test-run=0.25&test-zoom=2
const h = new URLSearchParams(location.hash.replace(/^#/, ''));
const fr = h.has('test-slider') ? parseFloat(h.get('test-slider')) : 0;
routeSlider.value = fr; setRoute(fr);
if (runSlider){ const fu = h.has('test-run') ? parseFloat(h.get('test-run')) : 0; runSlider.value = fu; setRun(fu); }
if (h.has('test-zoom')){ const z = parseFloat(h.get('test-zoom')); const cx = vb[0] + vb[2]/2, cy = vb[1] + vb[3]/2; vb = [cx - vb[2]/z/2, cy - vb[3]/z/2, vb[2]/z, vb[3]/z]; apply(); }
const box = svg.getBoundingClientRect(), cx = box.left + box.width / 2, cy = box.top + box.height / 2;
if (h.has('test-wheel')) svg.dispatchEvent(new WheelEvent('wheel', {deltaY: parseFloat(h.get('test-wheel')), clientX: cx, clientY: cy, bubbles: true, cancelable: true}));
if (h.has('test-drag')){
  const d = h.get('test-drag').split(',').map(Number), o = {clientX: cx, clientY: cy, pointerId: 1, bubbles: true};
  svg.dispatchEvent(new PointerEvent('pointerdown', o));
  svg.dispatchEvent(new PointerEvent('pointermove', Object.assign({}, o, {clientX: cx + d[0], clientY: cy + d[1]})));
  svg.dispatchEvent(new PointerEvent('pointerup', Object.assign({}, o, {clientX: cx + d[0], clientY: cy + d[1]})));
}
svg.dataset.routeLength = L.toFixed(6);
document.body.dataset.reportReady = '1';
})();
