#!/usr/bin/env bash
# Samples VmRSS / VmHWM of every `bipose train` process every 30 s.
while true; do
  for p in $(pgrep -f "bipose (train|eval)"); do
    o=$(tr '\0' ' ' < /proc/$p/cmdline 2>/dev/null | grep -o -- "--out [^ ]*" | cut -d' ' -f2)
    r=$(awk '/VmRSS|VmHWM/{printf "%s %s ", $1, $2}' /proc/$p/status 2>/dev/null)
    [ -n "$r" ] && echo "$(date -u +%H:%M:%S) $p $o $r"
  done
  sleep 30
done
