"""A stand-in for ``ros2 launch`` (which CI cannot install): start commands as children in
this process's own process group, and on SIGINT/SIGTERM stop them as launch does.

    python group_launcher.py SPEC.json

SPEC: ``{"dir": D, "commands": {name: argv}, "forward": bool}``. Each child's stdout/stderr go
to ``D/<name>.out|err``. Children stay in this process group (as launch's do), so a signal to
the group reaches every one of them, as a terminal's Ctrl-C does. With ``forward`` this process
also sends SIGINT to each running child when it gets a signal (launch's shutdown), so each child
gets the interrupt twice. When every child has exited, ``D/codes.json`` holds the exit codes.
"""

import json
import os
import signal
import subprocess
import sys

spec = json.loads(open(sys.argv[1]).read())
directory = spec['dir']
children: dict[str, subprocess.Popen] = {}


def on_signal(signum, frame):
    if spec.get('forward'):
        for child in children.values():
            if child.poll() is None:
                child.send_signal(signal.SIGINT)


signal.signal(signal.SIGINT, on_signal)
signal.signal(signal.SIGTERM, on_signal)
for name, argv in spec['commands'].items():
    children[name] = subprocess.Popen(argv, stdin=subprocess.DEVNULL,
                                      stdout=open(f'{directory}/{name}.out', 'wb'),
                                      stderr=open(f'{directory}/{name}.err', 'wb'))


def write(name, document):  # atomically: the test polls for these files
    with open(f'{directory}/{name}.tmp', 'w') as f:
        json.dump(document, f)
    os.replace(f'{directory}/{name}.tmp', f'{directory}/{name}')


write('started', {name: child.pid for name, child in children.items()})
write('codes.json', {name: child.wait() for name, child in children.items()})
