"""Parameter sweeps: a sweep file -> a validated grid -> sessions in chunks -> result files.

Split along its seams: :mod:`.plan` (the sweep file, the grid, counting, chunks), :mod:`.store`
(the result files, DIR/parts, resuming, reading them back), :mod:`.run` (chunks through the
engine, here or on Dask). The command line ``ccrl sweep``, which also writes the report, is
:mod:`ccrl_ros.studies.sweep`. Every public name is re-exported here; the sweep file's keys,
the result files and the choices: ``docs/sweeps.md``.
"""
from ccrl_ros.engine.sweep.plan import (ADVISOR_COLUMNS, ALL_KEYS, ALL_METHODS, BATCH_CELLS,
                                        COMBO_COLUMNS, FIELD_META, GRID_KEYS, MAX_COMBINATIONS,
                                        MAX_CURVE_CELLS, MAX_SESSIONS, METHODS, OVERRIDE_KEYS,
                                        INDEX_COLUMNS, PARAMS, SCALAR_KEYS, SWEPT_FIELDS,
                                        USES, VARIANT_KEYS, AdvisorSetting, Combination,
                                        SweepPlan, Variant, check_engine,
                                        check_scheduler, chunk_tasks, count_combinations,
                                        load_sweep, parse_sweep, plan_chunks, read_sweep_file,
                                        session_columns, sessions_per_batch, world_digest)
from ccrl_ros.engine.sweep.run import (CONNECT_TIMEOUT, WORKER_WAIT, advisor_details,
                                       batch_arrays, batch_measures, compute_chunk, run_sweep,
                                       trust_replay)
from ccrl_ros.engine.sweep.store import (MANIFEST, PARTS_DIR, PARTS_FORMAT, ROW_GROUP_ROWS,
                                         ChunkResult, SweepSummary, _Assembler, _Parts,
                                         _ResultWriter, plan_fingerprint, prepare_parts,
                                         read_results, sweep_lock)

__all__ = ['ADVISOR_COLUMNS', 'VARIANT_KEYS', 'AdvisorSetting', 'Variant', 'advisor_details',
           'trust_replay', 'read_results', 'ALL_KEYS', 'ALL_METHODS', 'BATCH_CELLS',
           'COMBO_COLUMNS', 'FIELD_META', 'GRID_KEYS',
           'MAX_COMBINATIONS', 'MAX_CURVE_CELLS', 'MAX_SESSIONS', 'METHODS', 'OVERRIDE_KEYS',
           'INDEX_COLUMNS', 'PARAMS', 'SCALAR_KEYS', 'SWEPT_FIELDS', 'USES', 'Combination',
           'SweepPlan', 'check_engine', 'check_scheduler', 'chunk_tasks',
           'count_combinations', 'load_sweep',
           'parse_sweep', 'plan_chunks', 'read_sweep_file', 'sessions_per_batch',
           'world_digest', 'CONNECT_TIMEOUT', 'WORKER_WAIT', 'compute_chunk', 'run_sweep',
           'batch_arrays', 'batch_measures', 'session_columns', 'PARTS_DIR', 'PARTS_FORMAT',
           'ROW_GROUP_ROWS', 'ChunkResult',
           'SweepSummary', '_Assembler', '_Parts', '_ResultWriter', 'plan_fingerprint',
           'prepare_parts', 'MANIFEST', 'sweep_lock']
