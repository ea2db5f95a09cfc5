# A study with people (docs/study.md): every participant advises the robot in every
# condition, in a counterbalanced order; `ccrl study config/studies/pilot.yaml --out DIR`.
study: {name: pilot, seed: 1, person: station}   # person: station (web) | teleop
session: {world: I, view: full, episodes: 60}     # any session field (no method, no seed)
system:                                           # optional: system-file keys for every session
  nodes:
    teleop_advisor: {timeout: 30.0}
conditions:                                       # each one a method section of a session
  - {method: ccrl, lam: 0.9, omega: 3}
  - {method: ia, psi: 0.7}
  - {method: combined, lam: 0.3, omega: 1, psi: 1}
order: latin                                      # latin | random (by the seed) | as_listed
participants:
  - p01                                           # a person at the station
  - {id: p02}
  - {id: sim-a, simulated: {model: reliable, rho: 0.9}}   # a simulated stand-in
