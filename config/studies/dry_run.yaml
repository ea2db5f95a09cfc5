# A dry run of a study with simulated stand-ins only (no person, no pauses): four advisors of
# known skill (reliable rho) over three conditions. ~2 min here:
#   ccrl study config/studies/dry_run.yaml --out /tmp/dry_run && ccrl analyze /tmp/dry_run
study: {name: dry-run, seed: 7}
session:
  world: I
  episodes: 12
  env: {max_steps: 60}
conditions:
  - {method: ccrl, lam: 1.0, omega: .inf, k: 2, warmup: guided, convergence: 'off'}
  - {method: ia, psi: 2.0}
  - {method: combined, lam: 1.0, omega: .inf, k: 2, psi: 2.0, warmup: guided, convergence: 'off'}
order: latin
participants:
  - {id: sim-95, simulated: {model: reliable, rho: 0.95}}
  - {id: sim-80, simulated: {model: reliable, rho: 0.8}}
  - {id: sim-60, simulated: {model: reliable, rho: 0.6}}
  - {id: sim-40, simulated: {model: reliable, rho: 0.4}}
