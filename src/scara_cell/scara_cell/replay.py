"""ROS-free core of bag replay: read a rosbag2 MCAP bag (`mcap`'s reader) and time it.

`read_bag` checks a bag against its own content before anything is replayed, and refuses
it with one line (ReplayError) when
- metadata.yaml is missing, unreadable or not rosbag2 bagfile information of one MCAP file
  in the bag folder;
- the MCAP file is truncated or damaged: header, footer, summary, chunk CRCs and every
  chunk readable (any parse failure of the file is "unreadable", never a traceback);
- metadata.yaml's totals (message_count, per-topic counts and types, starting time,
  duration, the file entry's) disagree with the MCAP's own summary statistics, or those
  with the messages the file really holds;
- the iteration the bag is labelled with (its folder name `iteration_NN`, the file name in
  metadata.yaml, custom_data `iteration` and `run_id`) disagrees with the one stored in it
  (the `iteration` of its /iteration_errors message, scara_interfaces/msg/IterationErrors,
  or the first value of a Float64MultiArray in bags written before it; the run id
  `<session>-<k>` in the header.frame_id of /joint_states, /joint_torque_cmd and
  /iteration_errors).
It returns every message's topic, log time and CDR bytes in log-time order (stable: file
order on ties), and each topic's type and offered QoS; `wall_offsets` maps log times to
seconds after the start for a rate factor.
"""

from __future__ import annotations

import re
import struct
import zlib
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

ERRORS_TOPIC = "/iteration_errors"
ERRORS_TYPE = "scara_interfaces/msg/IterationErrors"  # header.frame_id = run id
OLD_ERRORS_TYPE = "std_msgs/msg/Float64MultiArray"  # older bags: [k, e_max(4), e_rms(4)]
TAGGED = ("/joint_states", "/joint_torque_cmd")  # header.frame_id = run id '<session>-<k>'


class ReplayError(ValueError):
    """The bag cannot be replayed (missing, truncated, mislabelled, bad rate)."""


@dataclass(frozen=True)
class TopicInfo:
    name: str
    type_name: str
    qos: dict[str, Any] = field(default_factory=dict)


@dataclass
class BagContent:
    topics: dict[str, TopicInfo]
    messages: list[tuple[str, int, bytes]]  # (topic, log time ns, cdr)
    iteration: int | None = None  # stored in the bag (None: a bag of no iteration)
    run_id: str | None = None

    @property
    def duration_ns(self) -> int:
        if not self.messages:
            return 0
        return self.messages[-1][1] - self.messages[0][1]


def _flat(exc: BaseException) -> str:
    text = " ".join(str(exc).split()) or ("the file ends inside a record"
                                          if type(exc).__name__ == "EndOfFile" else "")
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def _field(info: dict[str, Any], p: Path, *keys: str) -> Any:
    """info[k1][k2]... of metadata.yaml, an int where the key names a count or a time."""
    cur: Any = info
    for k in keys:
        if not isinstance(cur, dict) or k not in cur:
            raise ReplayError(f"bag {p}: metadata.yaml has no '{'.'.join(keys)}'")
        cur = cur[k]
    if keys[-1] in ("message_count", "nanoseconds", "nanoseconds_since_epoch") and (
            isinstance(cur, bool) or not isinstance(cur, int)):
        raise ReplayError(f"bag {p}: metadata.yaml's '{'.'.join(keys)}' is not an integer: "
                          f"{cur!r}")
    return cur


def _metadata(p: Path) -> dict[str, Any]:
    try:
        doc = yaml.safe_load((p / "metadata.yaml").read_bytes())
    except (OSError, yaml.YAMLError, UnicodeDecodeError) as exc:
        raise ReplayError(f"bag {p}: metadata.yaml is unreadable: {_flat(exc)}") from exc
    info = doc.get("rosbag2_bagfile_information") if isinstance(doc, dict) else None
    if not isinstance(info, dict):
        raise ReplayError(f"bag {p}: metadata.yaml holds no rosbag2_bagfile_information")
    if info.get("storage_identifier") != "mcap":
        raise ReplayError(f"bag {p}: storage '{info.get('storage_identifier')}' is not "
                          "mcap")
    files = info.get("relative_file_paths")
    if not (isinstance(files, list) and len(files) == 1 and isinstance(files[0], str)
            and files[0] and Path(files[0]).name == files[0] and files[0] != ".."):
        raise ReplayError(f"bag {p}: metadata.yaml must name one .mcap file in the bag "
                          f"folder, got relative_file_paths {files!r}")
    return info


def _check_summary_crc(f: Any) -> None:
    """The footer's CRC32 of the summary section (the `mcap` reader leaves it unchecked;
    the chunks' own CRCs cover the messages)."""
    f.seek(-(8 + 29), 2)  # footer: opcode, length, summary_start, offset_start, crc; magic
    start, crc = struct.unpack("<Q8xI", f.read(29)[9:])
    if crc == 0:
        return  # written without one
    end = f.seek(0, 2) - 8 - 4
    f.seek(start)
    if zlib.crc32(f.read(end - start)) != crc:
        raise ValueError("the summary section's CRC does not match the footer's")


def _read_mcap(p: Path, path: Path) -> tuple[Any, list[tuple[int, int, bytes]]]:
    """(summary, [(channel id, log time, data)] in file order) of a whole MCAP file."""
    from mcap.reader import make_reader

    try:
        with open(path, "rb") as f:
            reader = make_reader(f, validate_crcs=True)
            reader.get_header()  # the leading magic and header record
            summary = reader.get_summary()
            if summary is None or summary.statistics is None:
                raise ReplayError(f"bag {p} is unreadable (truncated or damaged?): "
                                  f"{path.name} has no summary statistics")
            _check_summary_crc(f)
            msgs = [(m.channel_id, m.log_time, bytes(m.data)) for _, _, m in
                    reader.iter_messages(log_time_order=False)]
    except FileNotFoundError as exc:
        raise ReplayError(f"bag {p}: its file {path.name} is missing") from exc
    except ReplayError:
        raise
    except Exception as exc:  # noqa: BLE001 - any failure to parse the file's bytes
        raise ReplayError(f"bag {p} is unreadable (truncated or damaged?): "
                          f"{_flat(exc)}") from exc
    return summary, msgs


def _mislabelled(p: Path, what: str, claimed: Any, source: str, actual: Any,
                 unit: str = "") -> None:
    if claimed != actual:
        raise ReplayError(f"bag {p} is mislabelled: metadata.yaml claims {what} "
                          f"{claimed}{unit}, {source} {actual}{unit}")


def _check_totals(p: Path, info: dict[str, Any], summary: Any,
                  msgs: list[tuple[int, int, bytes]]) -> None:
    st, chans = summary.statistics, summary.channels
    topics = info.get("topics_with_message_count")
    if not isinstance(topics, list):
        raise ReplayError(f"bag {p}: metadata.yaml has no 'topics_with_message_count'")
    claimed: dict[str, tuple[str, int]] = {}
    for t in topics:
        name = _field(t, p, "topic_metadata", "name")
        claimed[name] = (_field(t, p, "topic_metadata", "type"), _field(t, p,
                                                                         "message_count"))
    by_topic = {c.topic: c for c in chans.values()}
    if set(claimed) != set(by_topic):
        raise ReplayError(f"bag {p} is mislabelled: metadata.yaml lists the topics "
                          f"{', '.join(sorted(claimed)) or 'none'}, the file holds "
                          f"{', '.join(sorted(by_topic)) or 'none'}")
    found = Counter(cid for cid, _, _ in msgs)
    for name, (typ, n) in claimed.items():
        ch = by_topic[name]
        schema = summary.schemas.get(ch.schema_id)
        _mislabelled(p, f"the type of {name} is", typ, "the file's schema",
                     schema.name if schema else None)
        stat = st.channel_message_counts.get(ch.id, 0)
        if n != stat or n != found.get(ch.id, 0):
            raise ReplayError(f"bag {p} is mislabelled: metadata.yaml claims {n} messages on "
                              f"{name}, the file holds {found.get(ch.id, 0)} (its summary "
                              f"says {stat})")
    total = _field(info, p, "message_count")
    start = _field(info, p, "starting_time", "nanoseconds_since_epoch")
    duration = _field(info, p, "duration", "nanoseconds")
    _mislabelled(p, "a total of", total, "the file's summary", st.message_count,
                 " messages")
    span = st.message_end_time - st.message_start_time if st.message_count else 0
    first = st.message_start_time if st.message_count else 0
    _mislabelled(p, "a starting time of", start, "the file's summary", first, " ns")
    _mislabelled(p, "a duration of", duration, "the file's summary", span, " ns")
    entries = info.get("files")
    if entries is not None:
        if not (isinstance(entries, list) and len(entries) == 1
                and isinstance(entries[0], dict)):
            raise ReplayError(f"bag {p}: metadata.yaml's 'files' must list its one file")
        e = entries[0]
        for what, got, want in (
                ("the file entry's message count", _field(e, p, "message_count"), total),
                ("the file entry's duration", _field(e, p, "duration", "nanoseconds"),
                 duration),
                ("the file entry's starting time",
                 _field(e, p, "starting_time", "nanoseconds_since_epoch"), start)):
            _mislabelled(p, what, got, "its totals", want)
    if msgs:
        times = [t for _, t, _ in msgs]
        if (min(times), max(times)) != (st.message_start_time, st.message_end_time):
            raise ReplayError(f"bag {p} is damaged: its summary says messages from "
                              f"{st.message_start_time} to {st.message_end_time} ns, the "
                              f"file holds {min(times)} to {max(times)} ns")


def _frame_id(data: bytes) -> str:
    """header.frame_id of a CDR message that starts with std_msgs/Header."""
    endian = "<" if data[1] == 1 else ">"
    (n,) = struct.unpack_from(endian + "I", data, 12)
    if n == 0 or 16 + n > len(data):
        raise ValueError(f"frame_id length {n} in a {len(data)}-byte message")
    return data[16:16 + n - 1].decode()


def _stored(p: Path, topics: dict[int, str], msgs: list[tuple[int, int, bytes]],
            types: dict[int, str]) -> tuple[list[tuple[str, int]], str | None]:
    """The iterations stored in the content ((source, k) pairs) and the run id."""
    from scara_cell.bag import typestore

    out: list[tuple[str, int]] = []
    run_ids: set[str] = set()
    try:
        for cid, _, data in msgs:
            topic = topics[cid]
            if topic == ERRORS_TOPIC and not out:  # one per bag; the first counts
                out.append((f"its {topic} message", _errors_iteration(data, types[cid])))
                if types[cid] == ERRORS_TYPE and (fid := _frame_id(data)):
                    run_ids.add(fid)
            elif topic in TAGGED:
                fid = _frame_id(data)
                if fid:  # the plant's held state between runs carries ''
                    run_ids.add(fid)
    except (ValueError, TypeError, KeyError, IndexError, struct.error,
            UnicodeDecodeError) as exc:
        raise ReplayError(f"bag {p} is damaged: {_flat(exc)}") from exc
    if len(run_ids) > 1:
        raise ReplayError(f"bag {p} is damaged: it mixes the runs {', '.join(sorted(run_ids))}")
    run_id = run_ids.pop() if run_ids else None
    if run_id is not None and (m := re.fullmatch(r".*-(\d+)", run_id)):
        out.append((f"its run id '{run_id}'", int(m.group(1))))
    return out, run_id


def _errors_iteration(data: bytes, type_name: str) -> int:
    """The iteration an /iteration_errors message is of."""
    from scara_cell.bag import typestore

    if type_name == ERRORS_TYPE:
        k = int(typestore().deserialize_cdr(data, ERRORS_TYPE).iteration)
        if k < 1:
            raise ValueError(f"{ERRORS_TOPIC} says iteration {k}, not an iteration")
        return k
    if type_name != OLD_ERRORS_TYPE:
        raise ValueError(f"{ERRORS_TOPIC} is a {type_name}, not a {ERRORS_TYPE}")
    v = typestore().deserialize_cdr(data, OLD_ERRORS_TYPE).data
    if len(v) == 0 or float(v[0]) != int(v[0]) or v[0] < 1:
        raise ValueError(f"{ERRORS_TOPIC} starts with {list(v[:1])}, not an iteration")
    return int(v[0])


def _check_iteration(p: Path, info: dict[str, Any], stored: list[tuple[str, int]],
                     run_id: str | None) -> int | None:
    labels: list[tuple[str, int]] = []
    if m := re.fullmatch(r"iteration_(\d+)", p.name):
        labels.append(("its folder name", int(m.group(1))))
    if m := re.fullmatch(r"iteration_(\d+)\.mcap", info["relative_file_paths"][0]):
        labels.append(("metadata.yaml's file name", int(m.group(1))))
    custom = info.get("custom_data") or {}
    if not isinstance(custom, dict):
        raise ReplayError(f"bag {p}: metadata.yaml's custom_data is not a mapping")
    if "iteration" in custom:
        if not re.fullmatch(r"\d+", str(custom["iteration"])):
            raise ReplayError(f"bag {p}: metadata.yaml's custom_data iteration "
                              f"{custom['iteration']!r} is not an iteration number")
        labels.append(("metadata.yaml's custom_data", int(custom["iteration"])))
    if "run_id" in custom and run_id is not None and str(custom["run_id"]) != run_id:
        raise ReplayError(f"bag {p} is mislabelled: metadata.yaml's custom_data says run "
                          f"'{custom['run_id']}', its messages carry run '{run_id}'")
    everything = labels + stored
    for source, k in everything[1:]:
        if k != everything[0][1]:
            raise ReplayError(f"bag {p} is mislabelled: {everything[0][0]} says iteration "
                              f"{everything[0][1]}, {source} iteration {k}")
    return stored[0][1] if stored else None


def _qos(channel: Any) -> dict[str, Any]:
    try:
        prof = yaml.safe_load(channel.metadata.get("offered_qos_profiles", "")) or []
        d = prof[0] if isinstance(prof, list) and prof and isinstance(prof[0], dict) else {}
    except yaml.YAMLError:
        d = {}
    return {k: d[k] for k in ("history", "depth", "reliability", "durability") if k in d}


def read_bag(folder: str | Path) -> BagContent:
    """All messages of a checked bag, sorted by log time (stable); ReplayError (one line)
    if the bag is missing, truncated or damaged, or its metadata disagrees with its file."""
    p = Path(folder)
    if not (p / "metadata.yaml").is_file():
        raise ReplayError(f"not a bag: {p} has no metadata.yaml")
    info = _metadata(p)
    summary, raw = _read_mcap(p, p / info["relative_file_paths"][0])
    names = {cid: ch.topic for cid, ch in summary.channels.items()}
    types = {cid: summary.schemas[ch.schema_id].name if ch.schema_id in summary.schemas
             else "" for cid, ch in summary.channels.items()}
    stored, run_id = _stored(p, names, raw, types)
    k = _check_iteration(p, info, stored, run_id)
    _check_totals(p, info, summary, raw)
    topics = {}
    for ch in summary.channels.values():
        topics[ch.topic] = TopicInfo(ch.topic, summary.schemas[ch.schema_id].name, _qos(ch))
    msgs = [(names[cid], int(t), data) for cid, t, data in raw]
    msgs.sort(key=lambda m: m[1])
    return BagContent(topics, msgs, k, run_id)


def wall_offsets(content: BagContent, rate: float) -> list[float]:
    """Seconds after the replay start at which each message is due (rate 2 = twice as
    fast)."""
    if not rate > 0:
        raise ReplayError(f"rate must be positive, got {rate}")
    if not content.messages:
        return []
    t0 = content.messages[0][1]
    return [(ns - t0) / 1e9 / rate for _, ns, _ in content.messages]
