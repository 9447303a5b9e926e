#!/usr/bin/env bash
# The 22-participant simulated run of study_protocols/paper_driving_study.yaml, end to end against a real
# server: start `interject serve` on a fresh SQLite file, let 22 bots take part through the HTTP and WebSocket
# API (streamed 20x faster than real time, which only synthetic participants may be), stop the server, and
# write the report. The bots are imperfect teachers (analysis/teacher.py): Boltzmann at half the robot's
# beta, one answer in ten the other way, log-normal answer times at the stream's speed-up. Run from the
# repository root with the venv active:  bash analysis/results/user_study_sim/run.sh
set -euo pipefail

OUT=analysis/results/user_study_sim
DB="$OUT/study.sqlite3"
WORK=var/user_study_sim
PORT=${PORT:-8765}
PARTICIPANTS=${PARTICIPANTS:-22}
CONCURRENCY=${CONCURRENCY:-4}
SEED=${SEED:-0}
TEACHER=${TEACHER:-beta=5,mistake=0.1}

rm -rf "$WORK" "$DB" "$DB.xz" "$DB-wal" "$DB-shm"
mkdir -p "$WORK"
export INTERJECT_VAR_DIR="$WORK" INTERJECT_SYNTHETIC_STREAM_SPEED=20 INTERJECT_EPISODE_WORKERS=2
interject db upgrade --db "sqlite:///$DB"
interject serve --protocol study_protocols/paper_driving_study.yaml --db "sqlite:///$DB" --port "$PORT" \
    > "$WORK/server.log" 2>&1 &
SERVER=$!
trap 'kill $SERVER 2>/dev/null || true' EXIT
for _ in $(seq 120); do
    curl -sf "http://127.0.0.1:$PORT/api/v1/health" > /dev/null && break
    sleep 1
done
time interject bots --url "http://127.0.0.1:$PORT" --study paper-driving-study -n "$PARTICIPANTS" \
    --concurrency "$CONCURRENCY" --seed "$SEED" --teacher "$TEACHER" --answer-time-scale 0.05 \
    --state "$WORK/bots.json" | tee "$WORK/bots.log"
kill -INT $SERVER
wait $SERVER || true
trap - EXIT
# One self-contained file: fold the write-ahead log in and compact.
python -c "import sqlite3, sys; c = sqlite3.connect(sys.argv[1]); c.execute('PRAGMA wal_checkpoint(TRUNCATE)'); c.execute('PRAGMA journal_mode=DELETE'); c.execute('VACUUM'); c.close()" "$DB"
interject report --db "sqlite:///$DB" --out "$OUT/report"
# What is committed: the database xz-compressed (about a sixth of its size); `xz -dk` gives it back.
xz -9 -k -f -T1 "$DB"
