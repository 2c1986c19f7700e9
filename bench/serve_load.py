"""Load on `blocks serve` over loopback (figures in docs/RESULTS.md): starts the server on a free port,
runs N concurrent sessions of M moves each (corpus instruction, restrictive advice, go: physics, the
board images and the move's GIF), then stops the server with SIGTERM and checks every session's log:
no line lost, none duplicated, every line whole JSON, numbered 0, 1, 2, ... Prints the time of a move
with its images (the "go" request, answered once its PNG and GIF are written) at the median and the
95th percentile, and of the other requests. Bounded: every session does its M moves, then it stops.

With --kill-after-lines K it sends SIGKILL to the server once the logs hold K lines, mid-load, and
checks that every line on disk is whole and that every request answered 200 before the kill has
its line (the server answers after the line is written and flushed).

With --think T each session pauses before every request for a time drawn uniformly from
[T/2, 3T/2] seconds (its own seeded draw): a participant reads the board and types. Without it the
sessions send without pause, so the server is saturated and the time is mostly the queue.

    /usr/bin/python3 bench/serve_load.py --blocks build/tools/blocks --models out/models/demo-m5 \
        [--sessions 20] [--moves 10] [--think T] [--json FILE] [--kill-after-lines K] [--server-args "..."]
Exit code 0 when every check holds.
"""
import argparse
import glob
import json
import os
import random
import re
import shlex
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time
import urllib.error
import urllib.request

p = argparse.ArgumentParser()
p.add_argument("--blocks", required=True)
p.add_argument("--models", required=True)
p.add_argument("--sessions", type=int, default=20)
p.add_argument("--moves", type=int, default=10)
p.add_argument("--split", default="dev")
p.add_argument("--data", default=os.environ.get("BLOCKS_DATA", ""))
p.add_argument("--json")
p.add_argument("--work", help="folder for the session logs (default: a fresh temporary one)")
p.add_argument("--kill-after-lines", type=int, default=0)
p.add_argument("--think", type=float, default=0.0, help="a participant's mean pause before each request (s)")
p.add_argument("--server-args", default="", help="more options for blocks serve")
args = p.parse_args()
if not (0 <= args.think <= 600):
    sys.exit("--think %r: a pause of 0 to 600 seconds" % args.think)

work = args.work or tempfile.mkdtemp(prefix="serve_load_")
os.makedirs(work, exist_ok=True)
sessions_dir = os.path.join(work, "sessions")
subprocess.run(["rm", "-rf", sessions_dir], check=True)
cmd = [args.blocks, "serve", "--port", "0", "--models", args.models, "--sessions", sessions_dir,
       "--max-sessions", str(max(64, args.sessions))]
if args.data:
    cmd += ["--data", args.data]
cmd += shlex.split(args.server_args)
server = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
port = None
banner = []
for line in server.stdout:
    banner.append(line)
    m = re.search(r"http://127\.0\.0\.1:(\d+)/", line)
    if m:
        port = int(m.group(1))
        break
if port is None:
    sys.exit("the server did not start:\n" + "".join(banner))
threading.Thread(target=lambda: [banner.append(l) for l in server.stdout], daemon=True).start()
base = "http://127.0.0.1:%d" % port

lock = threading.Lock()
times = {"start": [], "instruction": [], "advice": [], "go": [], "go_work": [], "go_queue": []}
answered = {}      # session -> number of requests answered 200 (each writes one line), before any kill
errors = []
retries_503 = [0]
killed = threading.Event()
ADVICE = ["the target is in the lower left", "the target is in the upper right", "the target is in the lower right",
          "the target is in the upper left"]


def post(path, body, key=None):
    """One request, sent again after Retry-After while the server answers 503; (status, json, seconds).
    key: the session's key (its start's answer), sent as X-Session-Key."""
    data = json.dumps(body).encode()
    headers = {"Content-Type": "application/json"}
    if key:
        headers["X-Session-Key"] = key
    t0 = time.perf_counter()
    while True:
        req = urllib.request.Request(base + path, data=data, headers=headers)
        try:
            with urllib.request.urlopen(req, timeout=300) as r:
                return r.status, json.loads(r.read()), time.perf_counter() - t0
        except urllib.error.HTTPError as e:
            if e.code == 503:
                with lock:
                    retries_503[0] += 1
                time.sleep(float(e.headers.get("Retry-After", "1")))
                continue
            return e.code, json.loads(e.read() or b"{}"), time.perf_counter() - t0


def run_session(k):
    rng = random.Random(k)
    try:
        status, s, dt = post("/api/sessions", {"participant": "load%02d" % (k % 5), "split": args.split, "index": 7 * k})
        if status != 200:
            raise RuntimeError("start: %d %s" % (status, s))
        sid, key = s["session"], s["key"]
        with lock:
            times["start"].append(dt)
            answered[sid] = ["load%02d" % (k % 5), 1]
        for m in range(args.moves):
            steps = [("instruction", {"corpus": True} if s.get("corpus") else {"text": "Move the left block to the right."}),
                     ("advice", {"text": rng.choice(ADVICE)}), ("go", {})]
            for name, body in steps:
                if args.think:
                    time.sleep(rng.uniform(0.5 * args.think, 1.5 * args.think))
                status, s, dt = post("/api/sessions/%s/%s" % (sid, name), body, key)
                if status != 200:
                    raise RuntimeError("%s: %d %s" % (name, status, s))
                with lock:
                    if not killed.is_set():
                        answered[sid][1] += 1
                    times[name].append(dt)
                    if name == "go" and "timing" in s:
                        times["go_work"].append(s["timing"]["work_s"])
                        times["go_queue"].append(s["timing"]["queue_s"])
        post("/api/sessions/%s/end" % sid, {}, key)
        with lock:
            if not killed.is_set():
                answered[sid][1] += 1
    except (OSError, RuntimeError, ValueError) as e:
        if not killed.is_set():
            with lock:
                errors.append("session %d: %s" % (k, e))


def count_lines():
    return sum(sum(1 for _ in open(f, "rb")) for f in glob.glob(os.path.join(sessions_dir, "*", "*.jsonl")))


t0 = time.perf_counter()
threads = [threading.Thread(target=run_session, args=(k,)) for k in range(args.sessions)]
for t in threads:
    t.start()
if args.kill_after_lines:
    while count_lines() < args.kill_after_lines and any(t.is_alive() for t in threads):
        time.sleep(0.01)
    with lock:  # from here, answers no longer count: the line of a request in flight may or may not be there
        killed.set()
        counted = {sid: n for sid, (_, n) in answered.items()}
    server.send_signal(signal.SIGKILL)
for t in threads:
    t.join()
wall = time.perf_counter() - t0
if not args.kill_after_lines:
    server.send_signal(signal.SIGTERM)
code = server.wait(timeout=120)

# The logs: every line whole JSON, seq 0..n-1, one session's lines only, none lost or duplicated.
problems = list(errors)
total_lines = 0
for sid, (participant, n) in sorted(answered.items()):
    path = os.path.join(sessions_dir, participant, sid + ".jsonl")
    raw = open(path, "rb").read()
    if raw and not raw.endswith(b"\n"):
        problems.append("%s: the last line is torn" % path)
    lines = raw.decode().splitlines()
    total_lines += len(lines)
    seqs = []
    for i, text in enumerate(lines):
        try:
            ev = json.loads(text)
        except ValueError:
            problems.append("%s:%d: not whole JSON" % (path, i + 1))
            continue
        seqs.append(ev.get("seq"))
        if ev.get("session") != sid:
            problems.append("%s:%d: a line of another session" % (path, i + 1))
    if seqs != list(range(len(seqs))):
        problems.append("%s: lines numbered %s, not 0..%d (lost or duplicated)" % (path, seqs[:12], len(seqs) - 1))
    if args.kill_after_lines:
        if len(lines) < counted.get(sid, 0):
            problems.append("%s: %d lines, but %d requests were answered before the kill" % (path, len(lines), counted[sid]))
    else:
        want = 2 + 3 * args.moves  # start, 3 per move, end by the participant
        if len(lines) != want:
            problems.append("%s: %d lines, want %d" % (path, len(lines), want))

summary = {"sessions": args.sessions, "moves_per_session": args.moves, "wall_seconds": round(wall, 2),
           "log_lines": total_lines, "answered_503_then_retried": retries_503[0], "server_exit": code,
           "cpus": len(os.sched_getaffinity(0)),
           "think_s": args.think}
for name, v in times.items():
    if v:
        v = sorted(v)
        summary[name] = {"n": len(v), "median_s": round(statistics.median(v), 3),
                         "p95_s": round(v[min(len(v) - 1, int(0.95 * len(v)))], 3), "max_s": round(v[-1], 3)}
if args.kill_after_lines:
    summary["killed_after_lines"] = args.kill_after_lines
elif code != 0:
    problems.append("the server exited %s after SIGTERM:\n%s" % (code, "".join(banner[-20:])))
print(json.dumps(summary, indent=1))
if args.json:
    with open(args.json, "w") as f:
        json.dump(summary, f, indent=1)
if problems:
    print("FAILED:\n  " + "\n  ".join(problems[:30]))
    sys.exit(1)
print("every check holds: %d lines, none lost, duplicated or torn" % total_lines)
