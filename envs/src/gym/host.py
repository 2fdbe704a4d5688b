"""An env host process (ARCHITECTURE.md, "The gymnasium bridge"): bridged envs stepped in a Python
process of their own, so that envs in different hosts step in parallel, each host with its own
interpreter lock. envs/src/gym/host.rs starts it as `python -c BOOT` with this file, bridge.py
and atari.py as arguments, and speaks to it over its stdin and stdout.

Every request is `op (u8), env (u32), length (u32)` and a payload; every reply is `status (u8:
0 done, 1 a Python error), length (u32)` and a payload (the error as one line), all little
endian. The envs are `Bridge` objects of bridge.py, numbered by the Rust side.
"""

import os
import signal
import struct
import sys

import soap_gym_bridge

NEW, RESET, STEP, RENDER, CLOSE = 1, 2, 3, 4, 5
HEADER = struct.Struct("<BII")
REPLY = struct.Struct("<BI")
STEP_HEAD = struct.Struct("<dBBBdB")


def one_line(err):
    """`TypeName: message` on one line, as the embedded bridge reports a Python exception."""
    return " ".join(f"{type(err).__name__}: {err}".split())


def read_exactly(stream, n):
    """`n` bytes, or None at the end of the stream (the parent has gone)."""
    data = bytearray()
    while len(data) < n:
        chunk = stream.read(n - len(data))
        if not chunk:
            return None
        data += chunk
    return bytes(data)


def new(payload):
    """A `Bridge` from its JSON arguments, and what the Rust side reads of it."""
    import importlib
    import json

    spec = json.loads(payload)
    for module in spec["imports"]:
        try:
            importlib.import_module(module)
        except Exception as e:
            raise ImportError(f"cannot import `{module}` (--gym-import): {one_line(e)}") from e
    bridge = soap_gym_bridge.Bridge(*spec["args"])
    described = {
        "note": bridge.note,
        "obs_low": bridge.obs_low,
        "obs_high": bridge.obs_high,
        "discrete": bridge.discrete,
        "n": getattr(bridge, "n", 0),
        "act_bounds": getattr(bridge, "act_bounds", None),
        "frame_shape": bridge.frame_shape,
    }
    return bridge, json.dumps(described).encode()


def step(bridge, payload):
    """One step: the action is an index (i64) or f32 bytes, by the payload's first byte."""
    action = struct.unpack("<q", payload[1:9])[0] if payload[0] == 0 else payload[1:]
    out = bridge.step(action)
    frame, reward, terminated, truncated = out[:4]
    game = len(out) == 6
    score, over = (out[4], out[5]) if game else (0.0, False)
    head = STEP_HEAD.pack(float(reward), terminated, truncated, game, float(score), bool(over))
    return head + frame


def render(bridge):
    picture = bridge.render()
    if picture is None:
        return b"\x00"
    height, width, rgb = picture
    return struct.pack("<BII", 1, height, width) + rgb


def serve(requests, replies):
    bridges = {}
    while True:
        header = read_exactly(requests, HEADER.size)
        if header is None:
            return
        op, env, length = HEADER.unpack(header)
        payload = read_exactly(requests, length)
        if payload is None:
            return
        try:
            if op == NEW:
                bridges[env], out = new(payload)
            elif op == RESET:
                seed = struct.unpack("<Q", payload[1:9])[0] if payload[0] else None
                out = bridges[env].reset(seed)
            elif op == STEP:
                out = step(bridges[env], payload)
            elif op == RENDER:
                out = render(bridges[env])
            elif op == CLOSE:
                bridges.pop(env).close()
                out = b""
            else:
                raise ValueError(f"unknown request {op}")
            status = 0
        except Exception as e:
            status, out = 1, one_line(e).encode()
        replies.write(REPLY.pack(status, len(out)))
        replies.write(out)
        replies.flush()


def main():
    # The parent stops on SIGINT at its next rollout boundary and needs its envs until then; it
    # ends this process when it exits.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # Replies go to the original stdout; anything an env prints goes to stderr instead.
    replies = os.fdopen(os.dup(1), "wb")
    os.dup2(2, 1)
    serve(sys.stdin.buffer, replies)


main()
