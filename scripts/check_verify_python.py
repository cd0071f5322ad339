#!/usr/bin/env python3
"""An independent check of `tandem-recorder verify` (issue 26): recordings
made for it (a clean lockstep run, the same file rewritten with one v one
unit in the last place off, a real-time `--late-input hold` run whose slave
is stopped from outside, a run whose master is SIGKILLed and restarted),
each read with Python's own MCAP library and checked with code of its own:

- the pairing: master ticks by stream, answers by the tick they answer,
  safe ticks by their time; the ticks both recorded, the held ticks and the
  longest held and safe runs, counted from the flags;
- the loop's algebra bit for bit: e = y - x, v = u + K e (in the order the
  slave sums it), u = A_d sin(w t) with t = k / rate;
- the dynamics to 1e-9: each recorded state one step on from the one
  before, integrated by scipy (DOP853, the contact at p2 = d2 as an event)
  from the model's equations with the input held as the slave applied it;

and compared with what `verify --json` says of the same file.

    python3 -m venv /tmp/cvx && /tmp/cvx/bin/pip install mcap scipy
    cargo build --release --workspace --bins
    /tmp/cvx/bin/python scripts/check_verify_python.py

Not part of CI (it needs PyPI). Prints one block per recording; exit 1 if
any comparison fails."""
import json
import math
import os
import signal
import struct
import subprocess
import sys
import tempfile
import time
import tomllib

import numpy as np
from mcap.reader import make_reader
from mcap.writer import Writer
from scipy.integrate import solve_ivp

BIN = "target/release"
TOLERANCE = 1e-9


def bits(x):
    return struct.unpack("<Q", struct.pack("<d", x))[0]


def read(path):
    """Messages by topic (file order), and the attachments."""
    topics, attachments = {}, {}
    with open(path, "rb") as f:
        reader = make_reader(f)
        for _, channel, message in reader.iter_messages():
            topics.setdefault(channel.topic, []).append(json.loads(message.data))
        f.seek(0)
        for attachment in make_reader(f).iter_attachments():
            attachments[attachment.name] = attachment.data.decode()
    return topics, attachments


class Model:
    """The plant of MODEL.md from a config.toml, and the loop's law."""

    def __init__(self, config, gains):
        p = config["plant"]
        self.m1, self.m2, self.c, self.c1 = p["m1"], p["m2"], p["c"], p["c1"]
        self.k, self.k2, self.d2 = p["k"], p["k2"], p["d2"]
        self.amplitude = config["drive"]["amplitude"]
        self.omega = config["drive"]["omega"]
        self.rate = config["loop"]["rate_hz"]
        self.K = [float(v) for v in gains["K"]]

    def field(self, s, inp):
        p1, v1, p2, v2 = s
        spring = self.k * (p1 - p2) + self.c * (v1 - v2)
        contact = self.k2 * max(0.0, p2 - self.d2)
        return [v1, (-spring - self.c1 * v1 + inp) / self.m1, v2, (spring - contact) / self.m2]

    def step(self, s, inp):
        """s one period on with `inp` held: piecewise across p2 = d2."""
        T = 1.0 / self.rate
        contact = lambda t, y: y[2] - self.d2
        t0, y0 = 0.0, np.array(s, dtype=float)
        for _ in range(8):
            sol = solve_ivp(lambda t, y: self.field(y, inp), (t0, T), y0, method="DOP853",
                            rtol=1e-13, atol=1e-15, events=contact)
            if sol.status == 1 and sol.t_events[0].size and sol.t_events[0][0] > t0 + 1e-12:
                t0 = sol.t_events[0][0]
                y0 = sol.y_events[0][0]
                continue
            return sol.y[:, -1]
        return y0

    def law(self, x, y, u):
        acc = 0.0
        for k, yi, xi in zip(self.K, y, x):
            acc = acc + k * (yi - xi)
        return u + acc

    def drive(self, tick):
        return self.amplitude * math.sin(self.omega * (tick / self.rate))


def state(s):
    return [s["p1"], s["v1"], s["p2"], s["v2"]]


def streams(masters):
    out, last = [[]], None
    for m in masters:
        if last is not None and m["seq"] <= last:
            out.append([])
        out[-1].append(m)
        last = m["seq"]
    return [s for s in out if s]


def answers(topics, rate):
    """Non-safe answers by segment and tick; safe ticks by segment."""
    segments, safe, last = [{}], [set()], None
    rows = zip(topics.get("/slave/state", []), topics.get("/sync/error", []),
               topics.get("/slave/control", []), topics.get("/loop/timing", []))
    for s, e, c, t in rows:
        if t["safe_mode"]:
            safe[-1].add(round(s["t"] * rate))
            continue
        if last is not None and s["master_seq"] <= last:
            segments.append({})
            safe.append(set())
        last = s["master_seq"]
        segments[-1][s["master_seq"]] = (s, e, c, t)
    return segments, safe


def longest_run(ticks):
    best = run = 0
    prev = None
    for k in sorted(ticks):
        run = run + 1 if prev is not None and k == prev + 1 else 1
        best, prev = max(best, run), k
    return best


def check(path, model):
    topics, _ = read(path)
    segments, safe = answers(topics, model.rate)
    figures = dict(compared=0, held=0, longest_held=0, longest_safe=0, algebra=None,
                   worst_step=0.0, steps=0)
    for index, stream in enumerate(streams(topics.get("/master/state", []))):
        seg = segments[index] if index < len(segments) else {}
        figures["longest_safe"] = max(figures["longest_safe"],
                                      longest_run(safe[index]) if index < len(safe) else 0)
        held_run, prev, applied = 0, None, None
        for m in stream:
            k = m["seq"]
            answer = seg.get(k)
            if answer is None:
                held_run, prev, applied = 0, None, None
                continue
            s, e, c, t = answer
            x, y = state(m), state(s)
            figures["compared"] += 1
            wrong = algebra(model, k, m, x, y, e, c)
            if wrong and figures["algebra"] is None:
                figures["algebra"] = (k, wrong)
            if prev is not None and prev[0] == k - 1:
                figures["worst_step"] = max(figures["worst_step"], dynamics(model, prev, x, y))
                figures["steps"] += 1
            held_run = held_run + 1 if t["held"] else 0
            figures["held"] += t["held"]
            figures["longest_held"] = max(figures["longest_held"], held_run)
            # What the slave's plant got: a held tick keeps the last input.
            applied = applied if t["held"] else c["v"]
            prev = (k, x, m["u"], y, applied) if applied is not None else None
    return figures


def algebra(model, k, m, x, y, e, c):
    """The first of e, v, u that differs from the loop's arithmetic, bit for bit."""
    for i, name in enumerate(["e1", "e2", "e3", "e4"]):
        if bits(e[name]) != bits(y[i] - x[i]):
            return f"/sync/error {name}"
    if bits(c["v"]) != bits(model.law(x, y, m["u"])):
        return "/slave/control v"
    if bits(m["u"]) != bits(model.drive(k)):
        return "/master/state u"
    return None


def dynamics(model, prev, x, y):
    _, x0, u0, y0, applied = prev
    dx = np.abs(model.step(x0, u0) - np.array(x)).max()
    dy = np.abs(model.step(y0, applied) - np.array(y)).max()
    return max(dx, dy)


def verify(path):
    out = subprocess.run([f"{BIN}/tandem-recorder", "verify", "--json", path],
                         capture_output=True, text=True)
    return out.returncode, json.loads(out.stdout)["verdicts"][0] if out.stdout else None


# --- the recordings made for the check -------------------------------------

def spawn(args, log):
    return subprocess.Popen(args, stdout=log, stderr=log)


def run(dir, name, lockstep, seconds, fault=None, extra=()):
    path = os.path.join(dir, f"{name}.mcap")
    run_id = f"pycheck-{name}-{os.getpid()}"
    log = open(os.path.join(dir, f"{name}.log"), "w")
    recorder = spawn([f"{BIN}/tandem-recorder", "record", "-o", path, "--run-id", run_id,
                      "--preset", "paper"], log)
    slave = spawn([f"{BIN}/tandem-slave", "--preset", "paper", "--run-id", run_id,
                   "--duration", str(seconds), *extra], log)
    master_args = [f"{BIN}/tandem-master", "--run-id", run_id, "--duration", str(seconds),
                   "--wait-subscribers", "2"] + (["--lockstep"] if lockstep else [])
    master = spawn(master_args, log)
    if fault:
        master = fault(master, slave, master_args, log)
    for p in (master, slave, recorder):
        p.wait(timeout=120)
    return path


def stop_slave(master, slave, _, __):
    time.sleep(1.5)
    slave.send_signal(signal.SIGSTOP)
    time.sleep(0.05)
    slave.send_signal(signal.SIGCONT)
    return master


def kill_master(master, slave, master_args, log):
    time.sleep(1.5)
    master.kill()
    master.wait()
    time.sleep(0.3)
    return spawn(master_args, log)


def nudge(source, target, tick):
    """`source` through Python's MCAP writer, /slave/control's v at `tick` one ulp up."""
    with open(source, "rb") as f, open(target, "wb") as out:
        reader = make_reader(f)
        writer = Writer(out)
        writer.start()
        schemas, channels, index = {}, {}, 0
        summary = reader.get_summary()
        for schema_id, schema in summary.schemas.items():
            schemas[schema_id] = writer.register_schema(schema.name, schema.encoding, schema.data)
        for channel_id, channel in summary.channels.items():
            channels[channel_id] = writer.register_channel(
                channel.topic, channel.message_encoding, schemas[channel.schema_id])
        for _, channel, message in reader.iter_messages():
            data = message.data
            if channel.topic == "/slave/control":
                if index == tick:
                    value = json.loads(data)
                    value["v"] = struct.unpack("<d", struct.pack("<Q", bits(value["v"]) + 1))[0]
                    data = json.dumps(value).encode()
                index += 1
            writer.add_message(channels[channel.id], message.log_time, data, message.publish_time,
                               message.sequence)
        f.seek(0)
        for attachment in make_reader(f).iter_attachments():
            writer.add_attachment(attachment.create_time, attachment.log_time, attachment.name,
                                  attachment.media_type, attachment.data)
        f.seek(0)
        for metadata in make_reader(f).iter_metadata():
            writer.add_metadata(metadata.name, metadata.metadata)
        writer.finish()


def compare(name, path, model, expect_exit):
    code, verdict = verify(path)
    mine = check(path, model)
    replay, timing = verdict["replay"], verdict["timing"]
    lines, ok = [], True

    def same(what, theirs, ours):
        nonlocal ok
        good = theirs == ours
        ok &= good
        lines.append(f"  {'ok ' if good else 'BAD'} {what}: verify {theirs}, python {ours}")

    same("ticks compared", replay["compared"], mine["compared"])
    same("held ticks", replay["held_ticks"], mine["held"])
    same("longest held run", timing["longest_held_run"], mine["longest_held"])
    same("longest safe run", timing["longest_safe_run"], mine["longest_safe"])
    divergence = replay["first_divergence"]
    theirs = None if divergence is None else (divergence["tick"], f"{divergence['topic']} {divergence['field']}")
    same("first divergence", theirs, mine["algebra"])
    same("exit", code, expect_exit)
    good = mine["worst_step"] <= TOLERANCE
    ok &= good
    lines.append(f"  {'ok ' if good else 'BAD'} dynamics: worst of {mine['steps']} steps "
                 f"{mine['worst_step']:.2e} (<= {TOLERANCE:.0e})")
    print(f"{name} ({os.path.basename(path)}): {'agree' if ok else 'DISAGREE'}")
    print("\n".join(lines))
    return ok


def main():
    dir = tempfile.mkdtemp(prefix="tandem-pycheck-")
    clean = run(dir, "clean", True, 5.0)
    _, attachments = read(clean)
    model = Model(tomllib.loads(attachments["config.toml"]), tomllib.loads(attachments["gains.toml"]))
    nudged = os.path.join(dir, "nudged.mcap")
    nudge(clean, nudged, 1234)
    held = run(dir, "held", False, 4.0, stop_slave, ("--late-input", "hold"))
    killed = run(dir, "killed", False, 4.0, kill_master)
    results = [
        compare("clean lockstep run", clean, model, 0),
        compare("one v one ulp up at tick 1234", nudged, model, 6),
        compare("--late-input hold, slave stopped 50 ms", held, model, 0),
        compare("master SIGKILLed, restarted (safe run past N_max)", killed, model, 4),
    ]
    print(f"{sum(results)} of {len(results)} recordings agree ({dir})")
    sys.exit(0 if all(results) else 1)


if __name__ == "__main__":
    main()
