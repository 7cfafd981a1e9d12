"""The recorder's ready file: how a supervisor knows the recorder is subscribed (pure).

The recorder (parameter ``ready_file``) writes this JSON file atomically once its bag is open and
every subscription exists, and rewrites it whenever the number of publishers matched on one of
its topics changes, and once more when it closes::

    {"state": "recording" | "closed" | "failed", "pid": 1234, "bag": "/abs/runs/demo",
     "topics": {"/wip/joint_states": {"type": "sensor_msgs/msg/JointState", "publishers": 1},
                ...},
     "pending": ["/other/topic"],      # requested topics whose type is not known yet
     "messages": 0}                    # written so far (exact in the final "closed" file)

A recorder whose writes failed (disk full) writes ``"state": "failed"`` with ``"error"`` (the
reason, naming the errno and the bag) and ``"on_disk"`` (messages per topic flushed before the
failure), and keeps that state to the end. A file still saying ``"recording"`` after the
recorder exited means it was killed before closing the bag (run ``wip-bag recover``).
:func:`record_state` turns the final document into one sentence for a run summary.

``publishers`` counts DDS publishers *matched* by the recorder's subscription, so once it is
``>= 1`` for a topic, every later message of those publishers reaches the recorder (reliable,
volatile QoS): a supervisor starts the recorder, waits for ``state == 'recording'``, starts the
nodes, waits until each topic it needs shows ``publishers >= 1``, then lets the plant run.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
import json
import os
from pathlib import Path
from typing import Any

from .metadata import BagError


def write_ready_file(path: str | os.PathLike[str], document: Mapping[str, Any]) -> None:
    """Write ``document`` as JSON to ``path`` atomically (temp file + rename)."""
    target = Path(path)
    tmp = target.with_name(f'.{target.name}.{os.getpid()}.tmp')
    tmp.write_text(json.dumps(document, indent=1, sort_keys=True), encoding='utf-8')
    os.replace(tmp, target)


def read_ready_file(path: str | os.PathLike[str]) -> dict[str, Any] | None:
    """The ready document, or ``None`` if the file does not exist yet."""
    try:
        text = Path(path).read_text(encoding='utf-8')
    except FileNotFoundError:
        return None
    try:
        document = json.loads(text)
    except json.JSONDecodeError as exc:  # written atomically, so this is not a partial write
        raise BagError(f'{path}: ready file is not valid JSON: {exc}') from None
    if not isinstance(document, dict) or 'state' not in document:
        raise BagError(f'{path}: not a recorder ready file')
    return document


def recording_with_publishers(path: str | os.PathLike[str],
                              topics: Iterable[str] = ()) -> dict[str, Any] | None:
    """The ready document if the recorder is recording and every topic in ``topics`` has a
    matched publisher; ``None`` otherwise. Use as a :func:`wip_control.tools.processes.wait_for`
    predicate.
    """
    document = read_ready_file(path)
    if document is None or document['state'] != 'recording':
        return None
    known = document.get('topics', {})
    for topic in topics:
        if known.get(topic, {}).get('publishers', 0) < 1:
            return None
    return document


def record_state(document: Mapping[str, Any] | None, exit_status: int | None = None
                 ) -> tuple[bool, str]:
    """``(complete, sentence)`` about a recording from the recorder's final ready document.

    Parameters
    ----------
    document
        The ready file's content after the recorder exited (``None``: no file).
    exit_status
        The recorder's exit status, if known (shown when the bag was not closed).

    Returns
    -------
    tuple of (bool, str)
        Whether the bag is complete (closed cleanly, no write failure), and what to tell the
        user: the message count, or why the record is incomplete and how to recover it.
    """
    if document is None:
        return False, 'record: INCOMPLETE: the recorder never wrote its ready file'
    bag = document.get('bag', '?')
    state = document.get('state')
    if state == 'closed' and exit_status in (0, None):
        return True, f'record: complete, {document.get("messages", 0)} messages in {bag}'
    if state == 'closed':
        return False, (f'record: INCOMPLETE: the recorder exited with status {exit_status} '
                       f'after closing {bag} ({document.get("messages", 0)} messages)')
    if state == 'failed':
        kept = sum(int(n) for n in dict(document.get('on_disk', {})).values())
        return False, (f'record: INCOMPLETE: {document.get("error", "write failed")}; '
                       f'{kept} messages on disk; recover with: wip-bag recover {bag} --out DIR')
    status = '' if exit_status is None else f' (exit status {exit_status})'
    return False, (f'record: INCOMPLETE: the recorder exited{status} without closing {bag}; '
                   f'recover with: wip-bag recover {bag}')
