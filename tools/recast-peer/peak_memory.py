# Peak memory of one command: its peak RSS and its peak anonymous memory (heap, stacks and
# written data, without the binary's own code pages), sampled from /proc/PID/smaps_rollup
# every millisecond. Prints "ANON_MB RSS_MB". Linux only.
#   python3 tools/recast-peer/peak_memory.py COMMAND [ARGS...]
import subprocess, sys, time
p = subprocess.Popen(sys.argv[1:], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
anon = rss = 0
while p.poll() is None:
    try:
        with open(f"/proc/{p.pid}/smaps_rollup") as f:
            for line in f:
                if line.startswith("Anonymous:"):
                    anon = max(anon, int(line.split()[1]))
                elif line.startswith("Rss:"):
                    rss = max(rss, int(line.split()[1]))
    except OSError:
        pass
    time.sleep(0.001)
print(anon // 1024, rss // 1024)
sys.exit(p.returncode)
