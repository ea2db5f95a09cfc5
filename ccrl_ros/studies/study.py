"""``ccrl study PROTOCOL.yaml --out DIR``: run a study, session after session; ``--resume DIR``.

Every session is one ``ccrl launch`` of a system file the study writes (the launcher is the
one session runner: its nodes, recorder, restarts and ordered stop), in a process of its own
that stops with the study (``PR_SET_PDEATHSIG``), so a killed study never leaves a session
running. Before each session of a person the study pauses until the experimenter ends it
(Enter, or the ``go`` file the experimenter's page writes: :func:`wait_for_go`); a simulated
participant runs without pauses. ``study_state.json`` says which session is done; a session
cut short (Ctrl-C, a kill, a failed node) is renamed ``<folder>.cut-<n>``, kept, and run
again from its start by ``--resume``. docs/study.md is the user's description.
"""
from __future__ import annotations

import copy
import os
import queue
import re
import select
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from typing import Any, Callable

from ccrl_ros import protocol, yaml_input
from ccrl_ros.analysis.study.study_data import (DONE, GO, PENDING, PROTOCOL_COPY, RUNNING, STATE,
                                                STATE_VERSION, STATUS, read_state, write_json)
from ccrl_ros.errors import ConfigError
from ccrl_ros.folder_lock import folder_lock
from ccrl_ros.studies.study_protocol import Protocol, Slot, load_protocol, plan

SYSTEM_FILE = 'study_system.yaml'
"""The system file of one session, in its folder (``ccrl launch`` writes its own inside)."""
URL_LINE = re.compile(r'station (\S+): (https?://\S+)')
"""The line the station prints when it serves (``ccrl launch --advisor station``)."""
POLL = 0.2
INTERRUPTED = 130
STALE_WAIT = 60.0
"""Seconds a resumed study waits for the launch of a killed one to stop its nodes."""

Say = Callable[[str], None]
Pause = Callable[[Slot, str], None]
"""``pause(slot, study_folder)``: returns when the experimenter ends the pause."""


def say_line(text: str) -> None:
    print(f'ccrl study: {text}', flush=True)


def system_mapping(proto: Protocol, slot: Slot, out_dir: str) -> dict[str, Any]:
    """The ``ccrl launch`` system file of one session of the study."""
    cfg = proto.config(slot.participant, slot.condition)
    system = copy.deepcopy(proto.system)
    nodes = system.setdefault('nodes', {})
    nodes.setdefault('learner', {})['study'] = protocol.encode_study(
        slot.study_fields(proto.info.name))
    system.update(session=cfg.to_mapping(), seeds=1, robots=1, record=True, out_dir=out_dir,
                  advisor='simulated' if slot.participant.simulated is not None
                  else proto.info.person)
    return system


def launch_command(system_file: str, domain_id: int | None, check: bool = False) -> list[str]:
    cmd = [sys.executable, '-m', 'ccrl_ros.cli', 'launch', system_file]
    if domain_id is not None:
        cmd += ['--domain-id', str(domain_id)]
    return cmd + (['--check'] if check else [])


def check_systems(proto: Protocol, domain_id: int | None) -> None:
    """Every kind of session the study will launch, checked by ``ccrl launch --check``
    (before anything starts): ConfigError with its one line otherwise."""
    seen: dict[tuple, Slot] = {}
    for slot in plan(proto):
        p = slot.participant
        key = (p.kind, repr(sorted((p.simulated or {}).items())), slot.condition.number)
        seen.setdefault(key, slot)
    with tempfile.TemporaryDirectory(prefix='ccrl_study_check_') as tmp:
        for i, slot in enumerate(seen.values()):
            path = os.path.join(tmp, f'{i}.yaml')
            with open(path, 'w', encoding='utf-8') as fh:
                yaml_input.dump(system_mapping(proto, slot, tmp), fh, sort_keys=False)
            done = subprocess.run(launch_command(path, domain_id, check=True),
                                  stdin=subprocess.DEVNULL, capture_output=True, text=True)
            if done.returncode != 0:
                lines = (done.stderr or done.stdout).strip().splitlines() or ['failed']
                why = lines[-1].split('error: ', 1)[-1].removeprefix(f'{path}: ')
                raise ConfigError(f'participants[{slot.participant.index}] in conditions['
                                  f'{slot.condition.number - 1}]', f'ccrl launch refuses the '
                                  f'session: {why}', proto.source)


# -- the pause -------------------------------------------------------------------------------

def wait_for_go(slot: Slot, folder: str) -> None:
    """Until the experimenter ends the pause: a line on stdin (Enter), or the ``go`` file in
    the study folder (written by the experimenter's page, or ``touch DIR/go``), removed
    then. Without terminal input (stdin at its end) only the file ends it."""
    go = os.path.join(folder, GO)
    watch = sys.stdin is not None and not sys.stdin.closed
    say_line(f'pause: next {slot.participant.id}, session {slot.position} of {slot.of}: '
             f"{slot.condition.label}; press Enter (or the experimenter's page: {go}) to "
             'start it')
    while True:
        if os.path.exists(go):
            os.remove(go)
            return
        if watch:
            try:
                ready = select.select([sys.stdin], [], [], POLL)[0]
            except (OSError, ValueError):
                ready, watch = [], False
            if ready:
                if sys.stdin.readline():
                    return
                watch = False     # stdin at its end: only the go file ends the pause
                say_line(f'no terminal input: waiting for {go}')
        else:
            time.sleep(POLL)


# -- one session ------------------------------------------------------------------------------

def _die_with_parent(parent: int) -> Callable[[], None]:
    def pre() -> None:
        import ctypes
        try:
            ctypes.CDLL('libc.so.6', use_errno=True).prctl(1, signal.SIGTERM)  # PDEATHSIG
        except OSError:
            pass
        if os.getppid() != parent:   # the study died before the prctl took effect
            os._exit(INTERRUPTED)
    return pre


def launches_of(system_file: str) -> list[int]:
    """The live ``ccrl launch`` processes of ``system_file`` (its absolute path, unique to one
    session of one study folder, in their command line; read from /proc)."""
    target = os.fsencode(os.path.abspath(system_file))
    found = []
    for name in os.listdir('/proc'):
        if not name.isdigit() or int(name) == os.getpid():
            continue
        try:
            with open(f'/proc/{name}/cmdline', 'rb') as fh:
                cmd = fh.read().split(b'\0')
        except OSError:
            continue
        if target in cmd and b'launch' in cmd:
            found.append(int(name))
    return sorted(found)


def finished_launches(where: str) -> list[str]:
    """The launch folders in a session's folder that finished: results.json written and the
    bag closed (its metadata.yaml written)."""
    try:
        names = os.listdir(where)
    except OSError:
        return []
    return sorted(d for d in names
                  if os.path.isfile(os.path.join(where, d, 'results.json'))
                  and os.path.isfile(os.path.join(where, d, 'bag', 'metadata.yaml')))


class StudyRun:
    """The sessions of one study folder, run in order from the first one not done."""

    def __init__(self, folder: str, proto: Protocol, domain_id: int | None = None,
                 say: Say = say_line, pause: Pause = wait_for_go) -> None:
        self.folder, self.proto, self.domain_id = os.path.abspath(folder), proto, domain_id
        self.say, self.pause = say, pause
        self.state = read_state(self.folder)
        self.slots = plan(proto)
        self.url = ''

    # -- state ------------------------------------------------------------------------------

    def save(self) -> None:
        write_json(os.path.join(self.folder, STATE), self.state)

    def status(self, state: str, slot: Slot | None = None) -> None:
        doc: dict[str, Any] = {'state': state, 'study': self.proto.info.name,
                               'go': os.path.join(self.folder, GO), 'url': self.url,
                               'done': sum(s['status'] == DONE
                                           for s in self.state['sessions']),
                               'sessions': len(self.state['sessions'])}
        if slot is not None:
            doc['session'] = dict(slot.study_fields(self.proto.info.name),
                                  label=slot.condition.label, kind=slot.participant.kind)
        write_json(os.path.join(self.folder, STATUS), doc)

    def cut(self, entry: dict[str, Any], why: str) -> None:
        """A session cut short: its folder renamed and kept, the session pending again."""
        entry.pop('launch_pid', None)
        src = os.path.join(self.folder, entry['dir'])
        if os.path.exists(src):
            n = len(entry['cut']) + 1
            while os.path.exists(f'{src}.cut-{n}'):
                n += 1
            os.rename(src, f'{src}.cut-{n}')
            entry['cut'].append(f'{entry["dir"]}.cut-{n}')
            self.say(f'{entry["dir"]} was cut short ({why}): kept as {entry["cut"][-1]}; it '
                     'runs again from its start')
        entry['status'], entry['launch_dir'] = PENDING, ''
        self.save()

    # -- the run ----------------------------------------------------------------------------

    def run(self) -> int:
        """Every session not done, in order; the exit code (0, 1 a session failed, 2
        refused, 130 interrupted)."""
        # As ccrl launch (launcher/sessions.py): Ctrl-C reaches the study even when it was
        # started with SIGINT ignored or blocked (a script's background job; both pass across
        # exec and Python keeps an inherited SIG_IGN), and so reaches its launches.
        old_int = signal.signal(signal.SIGINT, signal.default_int_handler)
        old_mask = signal.pthread_sigmask(signal.SIG_UNBLOCK, [signal.SIGINT, signal.SIGTERM])
        try:
            with folder_lock(self.folder, 'resume', 'is being run by another ccrl study (it '
                             "holds the folder's lock): stop it first"):
                self.state = read_state(self.folder)   # as the holder before us left it
                return self._run()
        finally:
            if old_int is not None:  # None: set outside Python
                signal.signal(signal.SIGINT, old_int)
            signal.pthread_sigmask(signal.SIG_SETMASK, old_mask)

    def _run(self) -> int:
        entries = self.state['sessions']
        self.state.pop('study_pid', None)      # older state files
        for entry in entries:
            where = os.path.join(self.folder, entry['dir'])
            if entry['status'] == RUNNING or (entry['status'] != DONE and os.path.exists(
                    where)):   # begun (perhaps not yet recorded running)
                self.wait_for_old_launch(where)
                found = finished_launches(where)
                if len(found) == 1:     # killed after the session ended, before it was saved
                    entry.pop('launch_pid', None)
                    entry['status'], entry['launch_dir'] = DONE, found[0]
                    self.save()
                    self.say(f'{entry["dir"]} had finished ({found[0]}): counted as done')
                    continue
                self.cut(entry, 'the study stopped during it')
        left = [(slot, e) for slot, e in zip(self.slots, entries) if e['status'] != DONE]
        if len(left) < len(entries):
            self.say(f'{len(entries) - len(left)} of {len(entries)} sessions done; '
                     f'continuing with {left[0][1]["dir"]}' if left else
                     'every session is done')
        for slot, entry in left:
            if slot.participant.simulated is None:
                self.status('paused', slot)
                self.pause(slot, self.folder)
            rc = self.session(slot, entry)
            if rc:
                self.status('stopped', slot)
                return rc
        self.status('done')
        self.say(f'{self.proto.info.name}: {len(entries)} sessions done -> {self.folder}; '
                 f'analyse it with: ccrl analyze {self.folder}')
        return 0

    def wait_for_old_launch(self, where: str) -> None:
        """The launch of a killed study, if one still runs this session (its nodes stopping,
        its bag closing), waited for; still running after STALE_WAIT: ConfigError (nothing
        renamed, nothing started on its domain)."""
        system_file = os.path.join(where, SYSTEM_FILE)
        pids = launches_of(system_file)
        if not pids:
            return
        self.say(f'waiting (up to {STALE_WAIT:g} s) for the launch of the killed study (pid '
                 f'{pids[0]}) to stop')
        deadline = time.monotonic() + STALE_WAIT
        while pids and time.monotonic() < deadline:
            time.sleep(POLL)
            pids = launches_of(system_file)
        if pids:
            raise ConfigError('resume', f'the launch of the killed study (pid {pids[0]}) still '
                              f'runs {system_file}: stop it, then --resume again')

    def session(self, slot: Slot, entry: dict[str, Any]) -> int:
        where = os.path.join(self.folder, entry['dir'])
        os.makedirs(where, exist_ok=True)
        path = os.path.join(where, SYSTEM_FILE)
        with open(path, 'w', encoding='utf-8') as fh:
            yaml_input.dump(system_mapping(self.proto, slot, where), fh, sort_keys=False)
        self.url = ''
        self.say(f'{slot.participant.id} ({slot.participant.kind}), session {slot.position} '
                 f'of {slot.of}: condition {slot.condition.number}, {slot.condition.label} '
                 f'-> {entry["dir"]}')
        proc = subprocess.Popen(launch_command(path, self.domain_id), stdin=subprocess.DEVNULL,
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                start_new_session=True, preexec_fn=_die_with_parent(
                                    os.getpid()))
        entry['status'], entry['launch_pid'] = RUNNING, proc.pid
        self.save()
        self.status('running', slot)
        rc = self.follow(proc, slot, where)
        if rc == 0:
            found = sorted(d for d in os.listdir(where)
                           if os.path.isfile(os.path.join(where, d, 'results.json')))
            if len(found) == 1:
                entry.pop('launch_pid', None)
                entry['status'], entry['launch_dir'] = DONE, found[0]
                self.save()
                return 0
            rc = 1
            self.say(f'{entry["dir"]}: ccrl launch ended with 0 but left {len(found)} '
                     'finished session folders')
        self.cut(entry, 'interrupted' if rc == INTERRUPTED else f'ccrl launch exit {rc}')
        return rc

    def follow(self, proc: subprocess.Popen, slot: Slot, where: str) -> int:
        """Forward the launch's output, note the station's address, wait for its end; a
        Ctrl-C (or SIGTERM) is passed on once, as the launch's own Ctrl-C."""
        lines: queue.Queue[str | None] = queue.Queue()

        def read() -> None:
            assert proc.stdout is not None
            for line in proc.stdout:
                lines.put(line)
            lines.put(None)
        threading.Thread(target=read, daemon=True).start()

        def on_term(_signum: int, _frame: Any) -> None:
            raise KeyboardInterrupt
        old = signal.signal(signal.SIGTERM, on_term)
        interrupted, next_scan = False, 0.0
        station = slot.participant.simulated is None and self.proto.info.person == 'station'
        try:
            while True:
                try:
                    try:
                        line = lines.get(timeout=POLL)
                    except queue.Empty:
                        line = ''
                    if line is None:
                        break
                    if line:
                        print(f'  {line.rstrip()}', flush=True)
                        self.note_url(line, slot)
                    if station and not self.url and time.monotonic() > next_scan:
                        next_scan = time.monotonic() + 1.0
                        self.scan_logs(where, slot)
                except KeyboardInterrupt:
                    if not interrupted:
                        interrupted = True
                        self.say('interrupted: stopping the session')
                        proc.send_signal(signal.SIGINT)
            rc = proc.wait()
        finally:
            signal.signal(signal.SIGTERM, old)
        return INTERRUPTED if interrupted else rc

    def note_url(self, line: str, slot: Slot) -> None:
        m = URL_LINE.search(line)
        # The latest line wins: a station restarted by the launch with port 0 serves anew.
        if m and m.group(2) != self.url:
            self.url = m.group(2)
            # status.json first: whoever reads the line (an experimenter, a test) finds the
            # address there too (the other order once showed the line with status url '').
            self.status('running', slot)
            self.say(f'{slot.participant.id} advises at {self.url} (session {slot.position} of '
                     f'{slot.of}, {slot.condition.label})')

    def scan_logs(self, where: str, slot: Slot) -> None:
        """The station's line in the session's node logs (when its output goes there)."""
        for root, _dirs, files in os.walk(where):
            for name in files:
                if name.endswith('.log'):
                    try:
                        with open(os.path.join(root, name), encoding='utf-8',
                                  errors='replace') as fh:
                            for line in fh:
                                self.note_url(line, slot)
                    except OSError:
                        continue


# -- the command line -------------------------------------------------------------------------

def new_study(protocol_path: str, folder: str, domain_id: int | None) -> Protocol:
    """Check the protocol and every session it implies, then create the study folder."""
    proto = load_protocol(protocol_path)
    if os.path.exists(folder) and (not os.path.isdir(folder) or os.listdir(folder)):
        raise ConfigError('out', f'{folder} exists and is not empty (a study is never '
                          'overwritten; continue one with --resume)')
    check_systems(proto, domain_id)
    os.makedirs(folder, exist_ok=True)
    shutil.copyfile(protocol_path, os.path.join(folder, PROTOCOL_COPY))
    sessions = [{'participant': s.participant.id, 'kind': s.participant.kind,
                 'condition': s.condition.number, 'method': s.condition.method.method,
                 'position': s.position, 'of': s.of,
                 'seed': proto.seed(s.participant, s.condition), 'dir': s.folder,
                 'status': PENDING, 'launch_dir': '', 'cut': []} for s in plan(proto)]
    write_json(os.path.join(folder, STATE), {'version': STATE_VERSION,
                                             'study': proto.info.name, 'sessions': sessions})
    return proto


def resumed_study(folder: str) -> Protocol:
    """The protocol of a study folder, checked against its state."""
    state = read_state(folder)
    proto = load_protocol(os.path.join(folder, PROTOCOL_COPY))
    want = [s.folder for s in plan(proto)]
    if want != [e['dir'] for e in state['sessions']]:
        raise ConfigError('resume', f'{folder}: {STATE} does not list the sessions of its '
                          f'{PROTOCOL_COPY} (was one of them edited?)')
    return proto
