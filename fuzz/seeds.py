#!/usr/bin/env python3
"""Writes the seed corpus of the fuzz target `load`, fuzz/corpus/load/ (no arguments; run
from anywhere). The folder is replaced as a whole, so it holds exactly what this script writes.

Each file's name says what the loader must do with it, and hgr-tests' `fuzz_seeds` test
checks that it does, with hgr-run's agent type `Agent<1008, 64, 8, 64>` (the fuzz target's):

- `ok-*.hgrb` loads and re-encodes to exactly its own bytes;
- `bad-<Error variant>-*.hgrb` is refused with that `hgr_runtime::Error` variant.

The valid blobs are encoded here from runtime/FORMAT.md alone, independently of the Rust
encoder (the script first re-encodes fixtures/v1/tiny.hgrb and checks it gets the committed
bytes), so the fuzz target's round-trip check is also a check of this second reading of the
spec. They come in several shapes: both environments, both encoders (absolute and relative codes), 1-, 2-, 3- and 5-byte
varints, the largest observation and the full hidden, K and logit capacities of the agent
type, 32 bin values, and special floats (-0.0, a subnormal, +-f32::MAX). Each refused blob is
one edit of a valid one (checksum recomputed unless the checksum is the edit): one per error
variant the loader returns, and one per branch of the header checks (`InvalidHeader`,
`Malformed`, `Truncated`). The committed fixture blobs are copied in as they are, one per
header shape (fixtures/maze9-task1-random has the same shape as maze9-task3-hgr).
"""
import random
import shutil
import struct
import zlib
from pathlib import Path

FUZZ = Path(__file__).resolve().parent
ROOT = FUZZ.parent
OUT = FUZZ / "corpus" / "load"

FIXTURES = ["v1/tiny.hgrb", "antgather-random/agent.hgrb", "maze7-task3-random/agent.hgrb",
            "maze9-task3-hgr/agent.hgrb"]

F32_MAX = struct.unpack("<f", b"\xff\xff\x7f\x7f")[0]
SUBNORMAL = struct.unpack("<f", b"\x01\x00\x00\x00")[0]
NAN = b"\x00\x00\xc0\x7f"
INF = b"\x00\x00\x80\x7f"


def varint(n):
    """Unsigned LEB128, the shortest form."""
    assert 0 <= n < 1 << 32
    out = bytearray()
    while n >= 0x80:
        out.append(n & 0x7F | 0x80)
        n >>= 7
    out.append(n)
    return bytes(out)


def f32s(values):
    return b"".join(struct.pack("<f", v) for v in values)


def parts(env=("ant", 2, 3), difference=True, hidden=2, k=1, t_teacher=2, heads=1, bins=2,
          values=(-1.0, 1.0), weights=None):
    """A v1 blob (without its checksum) as named parts, in wire order, so that an edit can
    replace one by name. env is ("maze", width, height, task or None) or ("ant", student_obs,
    teacher_obs); weights(layer, count) gives a layer's values (default: seeded uniform
    values in [-0.5, 0.5)). The defaults are fixtures/v1/tiny.hgrb's header."""
    p = {"magic": b"HGRB", "version": varint(1)}
    if env[0] == "maze":
        _, w, h, task = env
        p["env"] = varint(0) + bytes([w, h]) + (b"\x00" if task is None else bytes([1, task]))
        s = t = w * h * 7
    else:
        _, s, t = env
        p["env"] = varint(1) + varint(s) + varint(t)
    p["encoder"] = varint(1 if difference else 0)
    for name, n in (("hidden", hidden), ("k", k), ("t_teacher", t_teacher), ("heads", heads),
                    ("bins", bins)):
        p[name] = varint(n)
    p["bin_values"] = varint(len(values)) + f32s(values)
    a = heads * bins
    shapes = [(hidden, s), (k, hidden), (hidden, s), (hidden, hidden), (hidden, k), (a, hidden),
              (1, hidden), (hidden, t), (hidden, hidden), (k, hidden), (1, hidden), (k, 1)]
    p["layers.len"] = varint(len(shapes))
    for tag, (rows, cols) in enumerate(shapes):
        p[f"shape.{tag}"] = varint(tag) + varint(rows) + varint(cols)
    if weights is None:
        rng = random.Random(f"{env} {hidden} {k} {heads} {bins}")
        weights = lambda _layer, n: [rng.uniform(-0.5, 0.5) for _ in range(n)]  # noqa: E731
    for tag, (rows, cols) in enumerate(shapes):
        data = f32s(weights(tag, rows * cols))
        p[f"weights.{tag}"] = varint(len(data)) + data
    return p


def join(p, edits=None):
    """The blob of parts p with the named parts replaced by edits (bytes; b"" drops a part).
    The checksum is recomputed, unless edits has "crc"; "tail" is appended after it."""
    edits = dict(edits or {})
    for name in edits:
        assert name in p or name in ("crc", "tail"), name
    body = b"".join(edits.get(name, data) for name, data in p.items())
    crc = edits.get("crc", struct.pack("<I", zlib.crc32(body)))
    return body + crc + edits.get("tail", b"")


def tiny_weights(layer, n):
    """fixtures/v1/tiny.hgrb's weights: layer `tag` holds `tag + 1 + 0.25 i`."""
    return [layer + 1 + 0.25 * i for i in range(n)]


def seeds():
    tiny_parts = parts(weights=tiny_weights)
    tiny = join(tiny_parts)
    assert tiny == (ROOT / "fixtures/v1/tiny.hgrb").read_bytes(), "FORMAT.md misread"

    def tiny_with(edits):
        return join(tiny_parts, edits)

    def header(**kw):
        return join(parts(**kw))

    maze = parts(env=("maze", 5, 5, 2), difference=False, hidden=2, k=1, t_teacher=5, heads=1,
                 bins=6, values=())
    weights0 = tiny_parts["weights.0"]
    out = {
        # Valid, several shapes.
        "ok-maze5-task2": join(maze),
        "ok-maze6x5-no-task": header(env=("maze", 6, 5, None), hidden=3, k=2, t_teacher=7,
                                     heads=1, bins=6, values=()),
        # 12x12: 1008 observation values, the agent type's capacity.
        "ok-maze12-full-obs": header(env=("maze", 12, 12, 3), difference=False, hidden=1, k=1,
                                     t_teacher=1, heads=1, bins=6, values=()),
        # T_Tea u32::MAX is a 5-byte varint; special floats in the bin values and weights.
        "ok-ant-5-byte-varint": header(
            env=("ant", 2, 3), hidden=1, k=1, t_teacher=0xFFFFFFFF, heads=2, bins=3,
            values=(-0.0, SUBNORMAL, F32_MAX),
            weights=lambda layer, n: ([-0.0, 0.0, SUBNORMAL, -F32_MAX] * n)[:n]),
        "ok-ant-2-byte-lengths": header(env=("ant", 8, 9), difference=False, hidden=8, k=4,
                                        t_teacher=200, heads=3, bins=2, values=(-1.0, 1.0)),
        # Hidden 64, K 8, 8 x 8 logits: the agent type's full capacities; 16384-byte layers,
        # 3-byte lengths (the smallest value that needs three).
        "ok-ant-3-byte-lengths-full-capacity": header(
            env=("ant", 64, 100), hidden=64, k=8, t_teacher=50, heads=8, bins=8,
            values=[i - 3.5 for i in range(8)]),
        "ok-ant-32-bin-values": header(env=("ant", 3, 3), difference=False, hidden=2, k=2,
                                       t_teacher=3, heads=2, bins=32,
                                       values=[float(i) for i in range(32)]),
        # Relative teacher codes (encoder tags 2 and 3).
        "ok-tiny-difference-relative": tiny_with({"encoder": b"\x03"}),
        "ok-tiny-target-only-relative": tiny_with({"encoder": b"\x02"}),
        # Refused, one edit each.
        "bad-Truncated-empty": b"",
        "bad-Truncated-header": tiny[:20],
        "bad-Truncated-layer": tiny[:150],
        "bad-Truncated-checksum": tiny[:-2],
        "bad-BadMagic-hgrc": tiny_with({"magic": b"HGRC"}),
        "bad-UnsupportedVersion-2": tiny_with({"version": varint(2)}),
        "bad-Malformed-env-tag-7": tiny_with({"env": b"\x07\x02\x03"}),
        "bad-Malformed-encoder-tag-6": tiny_with({"encoder": b"\x06"}),
        # X-y subgoals (encoder tag 5) need AntGather's 125-value student observation.
        "bad-InvalidHeader-xy-goals-tiny": tiny_with({"encoder": b"\x05"}),
        "bad-Malformed-varint-6-bytes": tiny_with({"hidden": b"\x82\x80\x80\x80\x80\x00"}),
        "bad-Malformed-varint-fifth-byte-10": tiny_with({"hidden": b"\x82\x80\x80\x80\x10"}),
        "bad-Malformed-33-bin-values": tiny_with({"bin_values": varint(33) + f32s([0.0] * 33)}),
        "bad-Malformed-13-layers": tiny_with({"layers.len": varint(13)}),
        "bad-Malformed-layer-tag-12": tiny_with({"shape.3": b"\x0c\x02\x02"}),
        "bad-NonCanonicalVarint-version-81-00": tiny_with({"version": b"\x81\x00"}),
        "bad-NonCanonicalVarint-hidden-5-bytes": tiny_with({"hidden": b"\x82\x80\x80\x80\x00"}),
        "bad-NonCanonicalVarint-weights-len": tiny_with({"weights.0": b"\x90\x00" + weights0[1:]}),
        "bad-NonCanonicalOption-task-byte-2": join(maze, {"env": b"\x00\x05\x05\x02\x02"}),
        "bad-Checksum-flipped-bit": tiny[:100] + bytes([tiny[100] ^ 1]) + tiny[101:],
        "bad-TrailingBytes-one": tiny_with({"tail": b"\x00"}),
        "bad-InvalidHeader-t-teacher-0": tiny_with({"t_teacher": varint(0)}),
        "bad-InvalidHeader-hidden-0": header(hidden=0),
        "bad-InvalidHeader-maze-side-4": header(env=("maze", 4, 5, 1), heads=1, bins=6, values=()),
        "bad-InvalidHeader-maze-side-13": header(env=("maze", 5, 13, 1), hidden=1, heads=1,
                                                 bins=6, values=()),
        "bad-InvalidHeader-maze-task-4": join(maze, {"env": b"\x00\x05\x05\x01\x04"}),
        "bad-InvalidHeader-maze-2-heads": header(env=("maze", 5, 5, None), heads=2, bins=6,
                                                 values=()),
        "bad-InvalidHeader-maze-bin-values": header(env=("maze", 5, 5, None), heads=1, bins=6,
                                                    values=[0.0] * 6),
        "bad-InvalidHeader-student-obs-over-teacher": header(env=("ant", 4, 3)),
        "bad-InvalidHeader-student-obs-0": header(env=("ant", 0, 3)),
        "bad-InvalidHeader-one-value-per-bin": header(bins=3),
        "bad-InvalidHeader-bins-0": header(bins=0, values=()),
        # A layer of 2^32 - 1 rows: its byte count does not fit the wire's u32.
        "bad-InvalidHeader-layer-too-large": tiny_with({"hidden": varint(0xFFFFFFFF)}),
        "bad-LayerCount-11": tiny_with({"layers.len": varint(11), "shape.11": b"",
                                        "weights.11": b""}),
        "bad-LayerIdMismatch-layer-2-is-phi-l1": tiny_with({"shape.2": b"\x00\x02\x02"}),
        "bad-ShapeMismatch-phi-l1-cols-3": tiny_with({"shape.0": b"\x00\x02\x03"}),
        "bad-LayerLength-phi-l1-12-bytes": tiny_with({"weights.0": b"\x0c" + weights0[1:13]}),
        "bad-NonFiniteWeight-nan": tiny_with({"weights.0": weights0[:5] + NAN + weights0[9:]}),
        "bad-NonFiniteWeight-inf-last-weight": tiny_with({"weights.11": b"\x04" + INF}),
        "bad-NonFiniteWeight-bin-value-inf": tiny_with({"bin_values": b"\x02" + INF * 2}),
        # Valid blobs too large for the agent type.
        "bad-CapacityExceeded-obs-1009": header(env=("ant", 1, 1009), hidden=1),
        "bad-CapacityExceeded-k-9": header(k=9),
        "bad-CapacityExceeded-logits-65": header(heads=13, bins=5, values=[0.0] * 5),
    }
    return out


def main():
    written = seeds()
    if OUT.exists():
        shutil.rmtree(OUT)
    OUT.mkdir(parents=True)
    for fixture in FIXTURES:
        folder, file = fixture.split("/")
        name = "ok-fixture-" + (folder if file == "agent.hgrb" else Path(file).stem) + ".hgrb"
        shutil.copy(ROOT / "fixtures" / fixture, OUT / name)
    for name, data in written.items():
        (OUT / f"{name}.hgrb").write_bytes(data)
    total = sum(f.stat().st_size for f in OUT.iterdir())
    print(f"wrote {len(written) + len(FIXTURES)} seeds ({total} bytes) to {OUT}")


if __name__ == "__main__":
    main()
