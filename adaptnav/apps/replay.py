"""Offline replay: run the estimator over a wire-v1 recording (wire-v1 "Offline replay contract").

``adaptnav replay IN.mcap --output OUT.mcap [--config CONFIG.toml]`` reads every vehicle's sensor
and command channels, whatever their prefix (an engine per prefix), feeds them in ``log_time`` order
and writes the ``estimate``, ``params`` and ``event`` channels of every vehicle
under the same prefix. Outputs caused by an input message carry that message's ``log_time`` as
both ``log_time`` and ``publish_time``; no wall clock or random id enters the file, so two replays
of one input are byte-identical. A malformed message becomes an ``input_rejected`` event and the
run goes on; only an input that cannot be read at all stops it.

The stages are separate so that they can be timed one by one: :func:`read_recording` (file to
messages), :func:`replay_messages` (messages through the one ingest, :class:`~adaptnav.wire.ingest.Ingest`,
that the daemon uses too, to encoded outputs) and :class:`RecordingWriter` (outputs to file).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TextIO

from tqdm import tqdm

from adaptnav.config import EngineConfig
from adaptnav.io.mcap.recording import (
    RecordedMessage,
    RecordingError,
    RecordingWriter,
    read_recording,
    recording_axes,
    recording_message_count,
)
from adaptnav.wire.ingest import Ingest, IngestStats


@dataclass
class ReplayStats(IngestStats):
    """What one replay read and wrote (the ingest's counts, the wall time, how the input ended)."""

    wall_s: float = 0.0
    input_error: str | None = None
    """Why the input ended early (truncated or damaged), if it did."""
    truth: int = 0
    """Messages of the truth channels (``<prefix>/<vehicle>/truth``, a simulated recording's): read,
    counted among ``ignored``, never given to the estimator."""


BATCH = 256
"""Input messages taken per round: all parsed, then all fed to the engine, then all outputs encoded
(:meth:`~adaptnav.wire.ingest.Ingest.receive_many`)."""


def _batches(messages: Iterable[RecordedMessage]) -> Iterator[list[RecordedMessage]]:
    """``messages`` in lists of :data:`BATCH`; if reading raises, the messages read before come first."""
    batch: list[RecordedMessage] = []
    try:
        for m in messages:
            batch.append(m)
            if len(batch) == BATCH:
                yield batch
                batch = []
    except Exception:
        if batch:
            yield batch
        raise
    if batch:
        yield batch


def replay_messages(messages: Iterable[RecordedMessage], ingest: Ingest,
                    progress: tqdm | None = None) -> Iterator[tuple[str, int, bytes]]:
    """Feed recorded messages through ``ingest``; yield ``(topic, log_time_ns, payload)`` of every output.

    Outputs keep the engine's order and take the ``log_time`` of the input that caused them; the
    receive time the engine sees is the ``log_time`` too. If reading raises, the outputs of the
    messages read before come first. ``progress`` (a tqdm bar) is advanced batch by batch.
    """
    for batch in _batches(messages):
        if progress is not None:
            progress.update(len(batch))
        results = ingest.receive_many([(m.topic, m.data, m.log_time_ns) for m in batch])
        for m, published in zip(batch, results, strict=True):
            log_time = m.log_time_ns
            for p in published:
                yield p.key, log_time, p.payload


def replay(input_path: str | os.PathLike[str], output_path: str | os.PathLike[str],
           config: EngineConfig | None = None, progress: TextIO | None = None) -> ReplayStats:
    """Replay ``input_path`` into ``output_path`` (written completely or not at all).

    Raises :class:`RecordingError` if the input cannot be read at all. If it is cut short after
    some messages, the output holds everything up to there and ``input_error`` says why.
    The output's axis names are the input's, overridden by those the configuration declares.
    ``progress``: a stream (a terminal) to draw a progress bar on.
    """
    started = time.perf_counter()
    truth = [0]

    def counted(messages: Iterable[RecordedMessage]) -> Iterator[RecordedMessage]:
        for m in messages:
            if m.topic.endswith("/truth"):
                truth[0] += 1
            yield m

    messages: Iterable[RecordedMessage] = counted(read_recording(input_path))
    bar = None if progress is None else tqdm(total=recording_message_count(input_path), file=progress,
                                             unit="msg", unit_scale=True, desc="replay", mininterval=0.25)
    ingest = Ingest(config)
    axes = recording_axes(input_path) | {
        vehicle: list(v.axes) for vehicle, v in ingest.config.vehicles.items() if v.axes}
    output = Path(output_path)
    partial = output.with_name(output.name + ".partial")
    input_error = None
    try:
        with RecordingWriter(partial, axes=axes) as writer:
            try:
                write = writer.write
                for out_topic, log_time, payload in replay_messages(messages, ingest, bar):
                    write(out_topic, payload, log_time, log_time)
            except RecordingError as e:
                if ingest.stats.messages == 0:
                    raise
                input_error = str(e)
        os.replace(partial, output)
    except BaseException:
        partial.unlink(missing_ok=True)
        raise
    finally:
        if bar is not None:
            bar.close()
    return ReplayStats(**vars(ingest.stats), wall_s=time.perf_counter() - started, input_error=input_error,
                       truth=min(truth[0], ingest.stats.ignored))


def _summary(stats: ReplayStats) -> str:
    rate = f", {stats.samples / stats.wall_s:,.0f} samples/s" if stats.wall_s > 0 else ""
    read = [f"{stats.samples} samples", f"{stats.commands} commands"]
    if stats.truth:
        read.append(f"{stats.truth} truth messages (not estimator input)")
    others = stats.ignored - stats.truth
    if others:
        read.append(f"{others} other messages ignored (not inputs)")
    return (f"replayed {stats.messages} messages ({', '.join(read)}): {stats.estimates} estimates, "
            f"{stats.params} params, {stats.events} events ({stats.rejected} input_rejected) in "
            f"{stats.wall_s:.2f} s{rate}")


def run_replay(args: argparse.Namespace) -> int:
    """``adaptnav replay``: returns 0; 2 for an invalid configuration, 1 if it cannot do the work, each
    with a one-line reason on stderr (the policy of :mod:`adaptnav.apps.cli`)."""
    from adaptnav.apps.serve_config import engine_config_from_toml
    from adaptnav.config import with_adaptive_roles

    try:
        config = with_adaptive_roles(engine_config_from_toml(args.config) if args.config else None)
    except ValueError as e:
        print(f"adaptnav replay: {e}", file=sys.stderr)
        return 2
    try:
        stats = replay(args.input, args.output, config,
                       progress=sys.stderr if not args.no_progress and sys.stderr.isatty() else None)
    except RecordingError as e:
        print(f"adaptnav replay: {e}", file=sys.stderr)
        return 1
    except OSError as e:
        print(f"adaptnav replay: cannot write {args.output}: {e.strerror or e}", file=sys.stderr)
        return 1
    if stats.input_error is not None:
        print(f"adaptnav replay: warning: {stats.input_error}", file=sys.stderr)
    print(_summary(stats), file=sys.stderr)
    return 0
