#!/usr/bin/env bash
# Samples VmRSS / VmHWM (kB) of every `bipose train` and `bipose eval` process every 30 s:
# "HH:MM:SS PID OUT_DIR VmHWM: N VmRSS: N" per line. Usage: scripts/rss-monitor.sh >> LOG &  (RELIABILITY.md §10)
while true; do
  for p in $(pgrep -f "bipose (train|eval)"); do
    o=$(tr '\0' ' ' < /proc/$p/cmdline 2>/dev/null | grep -o -- "--out [^ ]*" | cut -d' ' -f2)
    r=$(awk '/VmRSS|VmHWM/{printf "%s %s ", $1, $2}' /proc/$p/status 2>/dev/null)
    [ -n "$r" ] && echo "$(date -u +%H:%M:%S) $p $o $r"
  done
  sleep 30
done
