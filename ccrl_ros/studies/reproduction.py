"""``ccrl reproduction DIR --run-extras --out docs/reproduction.md`` (the verb: cli/).

Runs the extra sweeps the report needs (:data:`EXTRAS`: world II and the alternative rules
that bear on Figs. 3/4, each derived from DIR's resolved sweep, so their sessions are paired
with DIR's) into ``DIR/extras/NAME``, then writes the report with
:func:`ccrl_ros.analysis.sweeps.reproduction.build_report`, which only reads results.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any, Callable, Mapping, Sequence


from ccrl_ros import yaml_input
from ccrl_ros.analysis.sweeps.reproduction import EXTRAS_DIR, _nearest, _read_json
from ccrl_ros.engine import sweep
from ccrl_ros.engine.sweep import SWEPT_FIELDS
from ccrl_ros.errors import ConfigError
from ccrl_ros.paper import FIG4_OMEGA, FIG_LAMBDA


@dataclass(frozen=True)
class Extra:
    """A small sweep derived from the main one (module docstring)."""

    name: str
    title: str
    build: Callable[[Mapping[str, Any]], dict]
    """main resolved sweep (run.json 'sweep') -> the extra's sweep mapping."""


def _inherit(main: Mapping[str, Any]) -> dict:
    """The scalars and the rule overrides of the main sweep, without the swept fields."""
    out: dict[str, Any] = {k: main[k] for k in ('replications', 'sessions', 'episodes', 'seed')
                           if k in main}
    for key in ('env', 'learner', 'advisor', 'method'):
        sub = dict(main.get(key) or {})
        for name in SWEPT_FIELDS.get(key, ()):
            sub.pop(name, None)
        out[key] = sub
    return out


def _world_ii(main: Mapping[str, Any]) -> dict:
    out = _inherit(main)
    out.update(description='World II: autonomous baseline and expert CCRL (paper III.F).',
               methods=['autonomous', 'ccrl'], worlds=['II'], views=['full', 'limited'],
               tau=[min(float(t) for t in main['tau'])], lam=list(main['lam']),
               omega=list(main['omega']), beta='paper')
    return out


def _fig_variant(**method: Any) -> Callable[[Mapping[str, Any]], dict]:
    def build(main: Mapping[str, Any]) -> dict:
        out = _inherit(main)
        finite = [o for o in main['omega'] if o != 'inf']
        # Fig. 4's Omega as the main sweep spells it (or its smallest finite Omega).
        fig4 = next((o for o in finite if o == FIG4_OMEGA), min(finite)) if finite else None
        omegas = (['inf'] if 'inf' in main['omega'] else []) + [fig4] if finite else ['inf']
        out['method'] = {**out['method'], **method}
        worlds = [w for w in main['worlds'] if w == 'I'] or list(main['worlds'])[:1]
        out.update(description='Figs. 3/4 with ' + ', '.join(
            f'method.{k} = {v}' for k, v in method.items()),
            methods=['ccrl'], worlds=worlds, views=list(main['views']), tau=list(main['tau']),
            lam=[_nearest([float(v) for v in main['lam']], FIG_LAMBDA)], omega=omegas,
            beta={w: main['beta'][w] for w in worlds})
        return out
    return build


EXTRAS: tuple[Extra, ...] = (
    Extra('world_II', 'World II: autonomous and expert CCRL', _world_ii),
    Extra('convergence_off', 'Figs. 3/4 with MethodConfig.convergence = off',
          _fig_variant(convergence='off')),
    Extra('mislead_all', 'Figs. 3/4 with MethodConfig.mislead_needs_help = false',
          _fig_variant(mislead_needs_help=False)),
)
"""The extra sweeps: world II, and the documented alternative rules that bear on Figs. 3/4
(named as in :data:`ccrl_ros.analysis.sweeps.reproduction.EXTRA_NAMES`, which the report reads)."""


def run_extras(main_dir: str, engine: str | None = None, force: bool = False,
               progress: bool = False, names: Sequence[str] | None = None) -> list[str]:
    """Run the missing extra sweeps (all with ``force``) into DIR/extras/NAME; their dirs."""
    info = _read_json(os.path.join(main_dir, 'run.json'))
    if not info:
        raise ConfigError('results', f'no run.json in {main_dir}; run `ccrl sweep` first')
    engine = engine or info.get('engine', 'numba')
    done = []
    for extra in EXTRAS:
        if names is not None and extra.name not in names:
            continue
        out = os.path.join(main_dir, EXTRAS_DIR, extra.name)
        if not force and os.path.exists(os.path.join(out, 'sessions.parquet')):
            done.append(out)
            continue
        os.makedirs(out, exist_ok=True)
        path = os.path.join(out, 'sweep.yaml')
        with open(path, 'w', encoding='utf-8') as fh:
            fh.write(f'# {extra.title}: derived from {os.path.abspath(main_dir)}/run.json by '
                     'ccrl_ros.studies.reproduction\n')
            yaml_input.dump(extra.build(info['sweep']), fh, sort_keys=False)
        sweep.run_sweep(sweep.load_sweep(path), out, engine=engine, progress=progress,
                        force=True)
        done.append(out)
    return done


if __name__ == '__main__':   # the command line moved to ccrl_ros/cli/ (issue 25)
    raise SystemExit('python -m ccrl_ros.studies.reproduction is now '
                     'ccrl reproduction (python -m ccrl_ros.cli reproduction)')
