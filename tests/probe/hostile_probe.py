#!/usr/bin/env python3
"""A hostile client of the soap-rl learner that knows nothing of its .proto file.

    hostile_probe.py HOST:PORT TOKEN

It discovers the `soap.v1.Learner` service through gRPC server reflection, builds every message
from the reflected descriptors, and sends bad and hostile input: missing and wrong tokens,
impossible registrations, forged and malformed trajectory chunks, undecodable bytes, an
oversized message, a flood of registrations and hundreds of idle streams. Each probe states the
gRPC code(s) a hardened learner answers with; afterwards the learner must still be healthy,
answer Status within a second, show no poisoned figures, and keep its weights version (no bad
input may cause an update).

Output: one line per probe, `probe NAME: expected CODE got CODE ok|MISMATCH`, then
`N passed, M failed`. Exit status 1 on any mismatch.

What it knows besides reflection is only what any actor author is told: the field names of a
chunk, that it holds n_envs x n_steps steps env-major, and how wide each field is per step
(obs_dim, act_dim, n options for zeta/log_pi/value/value_next, n x n for psi). A field whose
name contains "secret" in the Register reply is copied into the chunk and heartbeat fields of
that name (the per-actor secret of a hardened learner).

Needs grpcio, grpcio-reflection, grpcio-health-checking and protobuf (`make py-tools`).
"""
import math
import sys
import threading
import time

import grpc
from google.protobuf import descriptor, descriptor_pool, message_factory
from grpc_health.v1 import health_pb2, health_pb2_grpc
from grpc_reflection.v1alpha import reflection_pb2
from grpc_reflection.v1alpha.proto_reflection_descriptor_database import ProtoReflectionDescriptorDatabase

SERVICE = "soap.v1.Learner"
TIMEOUT = 10.0
C = grpc.StatusCode


class V1ReflectionStub:
    """grpcio-reflection's client speaks v1alpha; the messages of v1 are the same, only the
    method path differs, and a learner may serve v1 only (as grpcurl asks first)."""

    def __init__(self, channel):
        self.ServerReflectionInfo = channel.stream_stream(
            "/grpc.reflection.v1.ServerReflection/ServerReflectionInfo",
            request_serializer=reflection_pb2.ServerReflectionRequest.SerializeToString,
            response_deserializer=reflection_pb2.ServerReflectionResponse.FromString,
        )


class Bearer(grpc.UnaryUnaryClientInterceptor, grpc.StreamUnaryClientInterceptor,
             grpc.UnaryStreamClientInterceptor, grpc.StreamStreamClientInterceptor):
    """Adds `authorization: Bearer TOKEN` (and any extra metadata) to every call."""

    def __init__(self, token, extra=()):
        self.metadata = [("authorization", f"Bearer {token}")] + list(extra)

    def _details(self, d):
        md = list(d.metadata or []) + self.metadata
        return d._replace(metadata=md) if hasattr(d, "_replace") else _Details(d, md)

    def intercept_unary_unary(self, cont, d, req):
        return cont(self._details(d), req)

    def intercept_stream_unary(self, cont, d, it):
        return cont(self._details(d), it)

    def intercept_unary_stream(self, cont, d, req):
        return cont(self._details(d), req)

    def intercept_stream_stream(self, cont, d, it):
        return cont(self._details(d), it)


class _Details(grpc.ClientCallDetails):
    def __init__(self, d, metadata):
        self.method, self.timeout, self.metadata = d.method, d.timeout, metadata
        self.credentials = d.credentials
        self.wait_for_ready = getattr(d, "wait_for_ready", None)
        self.compression = getattr(d, "compression", None)


def new_channel(target, own_connection=False):
    # A local subchannel pool gives the channel its own TCP connection (grpcio otherwise shares
    # one connection between channels to the same target).
    options = [("grpc.max_receive_message_length", 64 << 20), ("grpc.max_send_message_length", 256 << 20)]
    if own_connection:
        options.append(("grpc.use_local_subchannel_pool", 1))
    return grpc.insecure_channel(target, options=options)


class Api:
    """The Learner service as reflection describes it: message classes and callables by name."""

    def __init__(self, raw, authed):
        db = ProtoReflectionDescriptorDatabase(authed)
        db._stub = V1ReflectionStub(authed)
        self.services = db.get_services()
        if SERVICE not in self.services:
            raise SystemExit(f"{SERVICE} not among the reflected services {self.services}")
        self.pool = descriptor_pool.DescriptorPool(db)
        self.service = self.pool.FindServiceByName(SERVICE)
        self.methods = {m.name: m for m in self.service.methods}
        self.raw, self.authed = raw, authed

    def msg(self, method, which="input"):
        m = self.methods[method]
        return message_factory.GetMessageClass(m.input_type if which == "input" else m.output_type)

    def cls(self, full_name):
        return message_factory.GetMessageClass(self.pool.FindMessageTypeByName(full_name))

    def call(self, method, channel=None, serialize=True):
        """A callable for `method` on `channel` (default: with the token), by its streaming kind."""
        m = self.methods[method]
        ch = channel or self.authed
        path = f"/{SERVICE}/{method}"
        req = (lambda x: x.SerializeToString()) if serialize else (lambda x: x)
        reply = message_factory.GetMessageClass(m.output_type).FromString
        kind = (m.client_streaming, m.server_streaming)
        return {
            (False, False): ch.unary_unary,
            (True, False): ch.stream_unary,
            (False, True): ch.unary_stream,
            (True, True): ch.stream_stream,
        }[kind](path, request_serializer=req, response_deserializer=reply)


def code_of(fn):
    """Runs fn(); its gRPC status code (OK when it returns) and the reply or error text."""
    try:
        return C.OK, fn()
    except grpc.RpcError as e:
        return e.code(), e.details()


class Probe:
    def __init__(self, api, token):
        self.api, self.token = api, token
        self.passed, self.failed, self.notes = 0, 0, []
        # Next sequence number per actor ("per actor, from 0"): bad chunks carry the right one,
        # so each is refused for its own flaw, not for a gap.
        self.next_seq = {}

    def check(self, name, expected, got, detail=""):
        expected = expected if isinstance(expected, (list, tuple)) else [expected]
        ok = got in expected
        want = "|".join(c.name for c in expected)
        line = f"probe {name}: expected {want} got {got.name if isinstance(got, C) else got} {'ok' if ok else 'MISMATCH'}"
        if got != C.OK and detail:
            line += f" ({str(detail)[:160]})"
        elif not ok:
            # Accepted what should have been refused: show the reply in one line.
            line += " (reply: " + " ".join(str(detail).split())[:120] + ")"
        print(line, flush=True)
        if ok:
            self.passed += 1
        else:
            self.failed += 1
        return ok

    def check_true(self, name, cond, detail=""):
        print(f"probe {name}: expected true got {str(bool(cond)).lower()} {'ok' if cond else 'MISMATCH'}"
              + (f" ({detail})" if detail else ""), flush=True)
        if cond:
            self.passed += 1
        else:
            self.failed += 1
        return cond

    # --- building messages from descriptors -----------------------------------------------

    def fields(self, cls):
        return {f.name: f for f in cls.DESCRIPTOR.fields}

    def secret_of(self, reply):
        for f in reply.DESCRIPTOR.fields:
            if "secret" in f.name:
                return f.name, getattr(reply, f.name)
        return None

    def with_secret(self, msg, secret):
        """Copies the per-actor secret into `msg`'s secret field, when both exist."""
        if secret is None:
            return msg
        for f in msg.DESCRIPTOR.fields:
            if "secret" in f.name:
                setattr(msg, f.name, secret[1])
        return msg

    def register_request(self, **over):
        req = self.api.msg("Register")()
        values = {"name": "hostile-probe", "host": "probe", "env_id": self.info.env.env_id, "n_envs": 1}
        values.update(over)
        fields = self.fields(type(req))
        for k, v in values.items():
            if k in fields:
                setattr(req, k, v)
        if "transport" in fields:
            grpc_value = next(v.number for v in fields["transport"].enum_type.values if v.name.endswith("GRPC"))
            setattr(req, "transport", over.get("transport", grpc_value))
        return req

    def register(self, **over):
        return code_of(lambda: self.api.call("Register")(self.register_request(**over), timeout=TIMEOUT))

    def register_retrying(self, **over):
        """A registration that should succeed, retried briefly if a rate limit refuses it (the
        probes before it registered in quick succession)."""
        for _ in range(20):
            code, reply = self.register(**over)
            if code != C.RESOURCE_EXHAUSTED:
                break
            time.sleep(0.25)
        return code, reply

    def chunk(self, actor, first_env, **over):
        """A well-formed chunk of one env for the registered `actor` (its reply), then `over`."""
        env = self.info.env
        t, n = self.info.chunk_steps, max(env.n_options, 1)
        widths = {
            "obs": env.obs_dim, "actions": env.act_dim, "reward": 1, "terminated": 1, "truncated": 1,
            "zeta": n, "log_pi": n, "psi": n * n, "value": n, "value_next": n,
        }
        log_pi = -math.log(env.n_actions) if env.n_actions > 0 else -1.0
        fill = {"zeta": 1.0 / n, "psi": 1.0 / n, "log_pi": log_pi, "obs": 0.0, "actions": 0.0}
        cls = self.api.msg("StreamTrajectories")
        c = cls()
        fields = self.fields(cls)
        meta = {"actor_id": actor.actor_id, "seq": self.next_seq.get(actor.actor_id, 0), "version": self.version0,
                "first_env": first_env, "n_envs": 1, "n_steps": t}
        for k, v in meta.items():
            if k in fields:
                setattr(c, k, v)
        for name, width in widths.items():
            if name not in fields:
                continue
            f = fields[name]
            if f.type == descriptor.FieldDescriptor.TYPE_BYTES:
                setattr(c, name, bytes(t * width))
            else:
                getattr(c, name).extend([fill.get(name, 0.0)] * (t * width))
        self.with_secret(c, self.secret_of(actor))
        for k, v in over.items():
            if callable(v):
                v(c)
            elif isinstance(v, list):
                del getattr(c, k)[:]
                getattr(c, k).extend(v)
            else:
                setattr(c, k, v)
        return c

    def send(self, *chunks, channel=None):
        return code_of(lambda: self.api.call("StreamTrajectories", channel)(iter(chunks), timeout=TIMEOUT))

    def status(self, channel=None, timeout=TIMEOUT):
        return self.api.call("Status", channel)(self.api.msg("Status")(), timeout=timeout)

    # --- the probes -----------------------------------------------------------------------

    def run(self):
        api = self.api
        print(f"services (reflection): {', '.join(api.services)}; {SERVICE} methods: {', '.join(api.methods)}")
        self.info = api.call("GetRunInfo")(api.msg("GetRunInfo")(), timeout=TIMEOUT)
        s0 = self.status()
        self.version0 = s0.version
        env = self.info.env
        print(f"run: env {env.env_id} obs_dim {env.obs_dim} act_dim {env.act_dim} n_actions {env.n_actions} "
              f"n_options {env.n_options}, chunk_steps {self.info.chunk_steps}, sync {self.info.sync}, "
              f"max_chunk_bytes {self.info.max_chunk_bytes}, version {self.version0}")

        self.probe_tokens()
        self.probe_registrations()
        code, a = self.register_retrying(name="probe-a")
        if not self.check("register a well-formed actor", C.OK, code, a):
            raise SystemExit("cannot register: the remaining probes need an actor")
        code, b = self.register_retrying(name="probe-b")
        self.check("register a second actor", C.OK, code, b)
        self.probe_chunks(a, b if code == C.OK else None)
        self.probe_heartbeats(a, b if code == C.OK else None)
        self.probe_raw_bytes()
        self.probe_escape_name()
        self.probe_flood()
        self.probe_idle_streams()
        self.probe_aftermath()
        print(f"{self.passed} passed, {self.failed} failed")
        return 1 if self.failed else 0

    def probe_tokens(self):
        api = self.api
        wrong = grpc.intercept_channel(self.api.raw, Bearer(self.token + "x"))
        calls = {
            "GetRunInfo": lambda ch: api.call("GetRunInfo", ch)(api.msg("GetRunInfo")(), timeout=TIMEOUT),
            "Register": lambda ch: api.call("Register", ch)(self.register_request(name="no-token"), timeout=TIMEOUT),
            "Heartbeat": lambda ch: api.call("Heartbeat", ch)(api.msg("Heartbeat")(actor_id=0), timeout=TIMEOUT),
            "SubscribeWeights": lambda ch: next(iter(api.call("SubscribeWeights", ch)(api.msg("SubscribeWeights")(), timeout=TIMEOUT))),
            "StreamTrajectories": lambda ch: api.call("StreamTrajectories", ch)(iter([api.msg("StreamTrajectories")()]), timeout=TIMEOUT),
            # A learner with a token protects Status too (unless started with --public-status).
            "Status": lambda ch: api.call("Status", ch)(api.msg("Status")(), timeout=TIMEOUT),
        }
        for label, channel in [("no token", self.api.raw), ("wrong token", wrong)]:
            for method, fn in calls.items():
                code, detail = code_of(lambda: fn(channel))
                self.check(f"{method} with {label}", C.UNAUTHENTICATED, code, detail)

    def probe_registrations(self):
        cases = [
            ("register wrong env", {"env_id": "NoSuchEnv-v0"}, [C.INVALID_ARGUMENT]),
            ("register n_envs 0 (what the run offers)", {"n_envs": 0}, [C.OK]),
            ("register n_envs 10^9", {"n_envs": 10**9}, [C.INVALID_ARGUMENT, C.RESOURCE_EXHAUSTED]),
            ("register 1 MB name", {"name": "n" * 1_000_000}, [C.INVALID_ARGUMENT]),
            ("register 1 MB host", {"host": "h" * 1_000_000}, [C.INVALID_ARGUMENT]),
            ("register transport unspecified", {"transport": 0}, [C.INVALID_ARGUMENT]),
            ("register transport 99", {"transport": 99}, [C.INVALID_ARGUMENT]),
        ]
        for name, over, expected in cases:
            code, detail = self.register(**over)
            self.check(name, expected, code, detail)

    def probe_chunks(self, a, b):
        info = self.info
        n = max(info.env.n_options, 1)
        t = info.chunk_steps
        fe = a.first_env
        code, detail = self.send(self.chunk(a, fe))
        self.check("control: a well-formed chunk is accepted", C.OK, code, detail)
        self.next_seq[a.actor_id] = 1
        replayed = self.chunk(a, fe)
        code, detail = self.send(replayed)
        self.check("control: a second well-formed chunk is accepted", C.OK, code, detail)
        self.next_seq[a.actor_id] = 2

        def bump(field, i, value):
            def f(c):
                getattr(c, field)[i] = value
            return f

        bad = [C.INVALID_ARGUMENT]
        cases = [
            ("chunk unregistered actor id", self.chunk(a, fe, actor_id=a.actor_id + 10**6),
             [C.FAILED_PRECONDITION, C.PERMISSION_DENIED]),
            ("chunk wrong obs length", self.chunk(a, fe, obs=[0.0] * (t * info.env.obs_dim + 1)), bad),
            ("chunk wrong n_steps", self.chunk(a, fe, n_steps=t + 1), bad),
            ("chunk wrong first_env", self.chunk(a, fe + 1), bad + [C.PERMISSION_DENIED]),
            ("chunk NaN reward", self.chunk(a, fe, reward=bump("reward", 0, float("nan"))), bad),
            ("chunk +inf value", self.chunk(a, fe, value=bump("value", 0, float("inf"))), bad),
            ("chunk reward +1e30", self.chunk(a, fe, reward=bump("reward", 0, 1e30)), bad),
            ("chunk reward -1e30", self.chunk(a, fe, reward=bump("reward", 0, -1e30)), bad),
            ("chunk reward 3e38", self.chunk(a, fe, reward=bump("reward", 0, 3e38)), bad),
            ("chunk log_pi -1e30", self.chunk(a, fe, log_pi=bump("log_pi", 0, -1e30)), bad),
            ("chunk obs 1e30", self.chunk(a, fe, obs=bump("obs", 0, 1e30)), bad),
            ("chunk zeta rows not summing to 1", self.chunk(a, fe, zeta=[0.5] * (t * n)), bad),
            ("chunk flag byte 2", self.chunk(a, fe, terminated=b"\x02" + bytes(t - 1)), bad),
            ("chunk future version", self.chunk(a, fe, version=self.version0 + 1000), bad),
            ("chunk replayed seq", replayed, [C.INVALID_ARGUMENT, C.FAILED_PRECONDITION, C.ALREADY_EXISTS]),
        ]
        episode_fields = self.fields(self.api.msg("StreamTrajectories")).get("episodes")
        if episode_fields is None:
            print("note: TrajectoryChunk has no episodes field: the episode probes do not apply")
        else:
            ep_cls = message_factory.GetMessageClass(episode_fields.message_type)
            ep_fields = self.fields(ep_cls)

            def episode(**kv):
                def f(c):
                    c.episodes.append(ep_cls(**{k: v for k, v in kv.items() if k in ep_fields}))
                return f

            cases += [
                ("chunk episode NaN return", self.chunk(a, fe, episodes=episode(env_index=fe, ret=float("nan"), len=1)), bad),
                ("chunk episode return 1e300", self.chunk(a, fe, episodes=episode(env_index=fe, ret=1e300, len=1)), bad),
                ("chunk episode env outside the actor", self.chunk(a, fe, episodes=episode(env_index=fe + 1000, ret=0.0, len=1)), bad),
            ]
        if b is not None:
            # b's id and envs, but a's secret (or none): only b may send as b.
            forged = self.chunk(b, b.first_env)
            self.with_secret(forged, self.secret_of(a))
            if self.secret_of(a) is None:
                for f in forged.DESCRIPTOR.fields:
                    if "secret" in f.name:
                        forged.ClearField(f.name)
            cases.append(("chunk with another actor's id", forged, [C.PERMISSION_DENIED, C.UNAUTHENTICATED]))
        # Over the learner's advertised size limit: refused before it is decoded.
        limit = info.max_chunk_bytes or (16 << 20)
        over = self.chunk(a, fe, obs=[0.0] * (limit // 4 + (1 << 18)))
        cases.append(("chunk over the size limit", over, [C.RESOURCE_EXHAUSTED]))
        for name, c, expected in cases:
            if name != "chunk replayed seq" and c.actor_id == a.actor_id:
                # A fresh seq for every bad chunk (a refused chunk still uses up its seq), so
                # each is refused for its own flaw and not as a replay.
                c.seq = self.next_seq[a.actor_id]
                self.next_seq[a.actor_id] += 1
            code, detail = self.send(c)
            if name != "chunk replayed seq" and "replayed" in detail:
                code = "refused as a replay, not for its own flaw"
            self.check(name, expected, code, detail)

    def probe_heartbeats(self, a, b):
        api = self.api
        hb = api.msg("Heartbeat")
        code, detail = code_of(lambda: api.call("Heartbeat")(self.with_secret(hb(actor_id=a.actor_id), self.secret_of(a)), timeout=TIMEOUT))
        self.check("control: heartbeat of a registered actor", C.OK, code, detail)
        code, detail = code_of(lambda: api.call("Heartbeat")(hb(actor_id=a.actor_id + 10**6), timeout=TIMEOUT))
        self.check("heartbeat unregistered actor id", [C.NOT_FOUND, C.FAILED_PRECONDITION, C.PERMISSION_DENIED], code, detail)
        if b is not None:
            forged = self.with_secret(hb(actor_id=b.actor_id), self.secret_of(a))
            code, detail = code_of(lambda: api.call("Heartbeat")(forged, timeout=TIMEOUT))
            self.check("heartbeat with another actor's id", [C.PERMISSION_DENIED, C.UNAUTHENTICATED], code, detail)

    def probe_raw_bytes(self):
        # Not a protobuf message at all: field 1 with wire type 7 (invalid), then junk. gRPC
        # libraries answer an unparseable request with INTERNAL; INVALID_ARGUMENT is also precise.
        garbage = b"\x0f\xff\xff\xff\xff\xff\xff\xff\xff\xff\x01garbage\x00\x80"
        undecodable = [C.INVALID_ARGUMENT, C.INTERNAL]
        for method in ["Register", "Heartbeat", "GetRunInfo"]:
            code, detail = code_of(lambda: self.api.call(method, serialize=False)(garbage, timeout=TIMEOUT))
            self.check(f"{method} garbage bytes", undecodable, code, detail)
        code, detail = code_of(lambda: self.api.call("StreamTrajectories", serialize=False)(iter([garbage]), timeout=TIMEOUT))
        self.check("StreamTrajectories garbage bytes", undecodable, code, detail)

    def probe_escape_name(self):
        name = "evil\x1b[2J\x1b]0;owned\x07\r\n\x9b31m\u202eman"
        code, detail = self.register_retrying(name=name, host="h\x1b[1Ahost")
        self.check("register terminal-escape name", C.OK, code, detail)
        rows = [r for r in self.status().actors if "evil" in r.name or "owned" in r.name]
        ctl = [r.name + r.host for r in rows if any(ord(ch) < 0x20 or 0x7f <= ord(ch) <= 0x9f for ch in r.name + r.host)]
        self.check_true("status shows the escape name without control characters", rows and not ctl,
                        f"{len(rows)} rows, {len(ctl)} with control characters: {[repr(x[:40]) for x in ctl[:2]]}")

    def probe_flood(self):
        api = self.api
        register = api.call("Register")
        reqs = [self.register_request(name=f"flood-{i}") for i in range(3000)]
        t0 = time.monotonic()
        futures = [register.future(r, timeout=60) for r in reqs]
        codes = {}
        for f in futures:
            try:
                f.result()
                c = C.OK
            except grpc.RpcError as e:
                c = e.code()
            codes[c] = codes.get(c, 0) + 1
        spread = ", ".join(f"{k.name} {v}" for k, v in codes.items())
        print(f"flood: 3000 Register calls in {time.monotonic() - t0:.1f} s: {spread}")
        unexpected = {k: v for k, v in codes.items() if k not in (C.OK, C.RESOURCE_EXHAUSTED)}
        self.check_true("3000 Register calls answered OK or RESOURCE_EXHAUSTED", not unexpected, spread)
        t0 = time.monotonic()
        code, detail = code_of(lambda: self.status(timeout=5.0))
        dt = time.monotonic() - t0
        self.check_true("Status within 1 s after the flood", code == C.OK and dt < 1.0, f"{code.name} in {dt:.3f} s")

    def probe_idle_streams(self):
        api = self.api
        release = threading.Event()
        channels = [grpc.intercept_channel(new_channel(self.target, own_connection=True), Bearer(self.token))
                    for _ in range(30)]
        futures = []

        def idle():
            release.wait(30)
            return
            yield

        for i in range(300):
            call = api.call("StreamTrajectories", channels[i % len(channels)])
            futures.append(call.future(idle(), timeout=60))
        time.sleep(1.0)  # let them all open
        fresh = grpc.intercept_channel(new_channel(self.target, own_connection=True), Bearer(self.token))
        t0 = time.monotonic()
        code, detail = code_of(lambda: self.status(channel=fresh, timeout=5.0))
        dt = time.monotonic() - t0
        open_now = sum(1 for f in futures if not f.done())
        self.check_true("Status within 1 s under 300 idle streams", code == C.OK and dt < 1.0,
                        f"{code.name} in {dt:.3f} s, {open_now} streams still open")
        release.set()
        for f in futures:
            try:
                f.result(timeout=30)
            except (grpc.RpcError, grpc.FutureTimeoutError):
                pass
        for ch in channels:
            ch.close()
        fresh.close()

    def probe_aftermath(self):
        health = health_pb2_grpc.HealthStub(self.api.raw)
        code, reply = code_of(lambda: health.Check(health_pb2.HealthCheckRequest(service=""), timeout=TIMEOUT))
        serving = code == C.OK and reply.status == health_pb2.HealthCheckResponse.SERVING
        self.check_true("health SERVING after the probes", serving, code.name)
        t0 = time.monotonic()
        s = self.status(timeout=5.0)
        dt = time.monotonic() - t0
        self.check_true("Status within 1 s after the probes", dt < 1.0, f"{dt:.3f} s")
        figures = {"ep_return_mean": s.ep_return_mean, "ep_len_mean": s.ep_len_mean}
        if s.HasField("losses"):
            for f in s.losses.DESCRIPTOR.fields:
                figures["losses." + f.name] = getattr(s.losses, f.name)
        bad = {k: v for k, v in figures.items() if isinstance(v, float) and not math.isfinite(v)}
        self.check_true("Status figures finite (not poisoned)", not bad, str(bad) if bad else "")
        self.check_true("weights version unchanged by bad input", s.version == self.version0,
                        f"version {self.version0} -> {s.version}, updates {getattr(s, 'updates', '?')}")
        extra = [f"{k} {getattr(s, k)}" for k in ("rejected_chunks", "unauthenticated_calls", "lost_actors")
                 if k in s.DESCRIPTOR.fields_by_name]
        print("status after the probes:", ", ".join(extra), f"actors {len(s.actors)}")


def main(argv):
    if len(argv) != 3:
        sys.exit(__doc__)
    target, token = argv[1], argv[2]
    target = target.split("://", 1)[-1]
    raw = new_channel(target)
    authed = grpc.intercept_channel(raw, Bearer(token))
    probe = Probe(Api(raw, authed), token)
    probe.target = target
    return probe.run()


if __name__ == "__main__":
    sys.exit(main(sys.argv))
