#!/usr/bin/env python3
"""symlight's OpenCue submitter: one job per capture-set version, one layer, one frame.

Built with OpenCue's own client libraries (opencue-pyoutline, opencue-pycue 1.37 from PyPI), so
the job spec is what the studio's Cuebot expects. The watcher runs this with the Python given by
`symlight watch --executor opencue --opencue-python PYTHON`; it is embedded in the symlight binary
and written to OUT/.symlight/opencue/ at start.

  submit --tag TAG --script SCRIPT --spec SPEC.xml [--show S] [--shot S] [--user U]
         [--cores N] [--memory 4g] [--service S] [--tags T] [--dry-run]
      Build the job, write its spec to SPEC.xml, and (unless --dry-run) launch it on Cuebot
      (OPENCUE_HOSTS / opencue.yaml say where). Prints the job name.
  state --tag TAG
      Print the job's state as Cuebot reports it (PENDING, FINISHED, ...), or GONE.
"""
import argparse
import sys


def build(args):
    import outline
    import outline.cuerun
    from outline.backend import cue
    from outline.modules.shell import Shell

    job = outline.Outline(args.tag, show=args.show, shot=args.shot, user=args.user)
    layer_args = {"command": ["/bin/sh", args.script], "range": "1", "chunk": 1, "cores": args.cores}
    if args.memory:
        layer_args["memory"] = args.memory
    if args.service:
        layer_args["service"] = args.service
    if args.tags:
        layer_args["tags"] = args.tags
    job.add_layer(Shell("ingest", **layer_args))
    launcher = outline.cuerun.OutlineLauncher(job, user=args.user, nomail=True, maxretries=0)
    return job, launcher, cue.serialize_simple(launcher)


def submit(args):
    _, launcher, spec = build(args)
    with open(args.spec + ".partial", "w") as f:
        f.write(spec)
    import os
    os.replace(args.spec + ".partial", args.spec)
    if not args.dry_run:
        import opencue
        jobs = opencue.api.launchSpec(spec)
        if not jobs:
            sys.exit("Cuebot accepted the spec but returned no job")
    print(args.tag)


def state(args):
    import opencue
    from opencue_proto import job_pb2

    try:
        job = opencue.api.findJob(args.tag)
    except opencue.exception.EntityNotFoundException:
        print("GONE")
        return
    # findJob sees active jobs only; a finished one is reported through its exit record.
    print(job_pb2.JobState.Name(job.state()))


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    s = sub.add_parser("submit")
    s.add_argument("--tag", required=True)
    s.add_argument("--script", required=True)
    s.add_argument("--spec", required=True)
    s.add_argument("--show", default="symlight")
    s.add_argument("--shot", default="ingest")
    s.add_argument("--user", default="symlight")
    s.add_argument("--cores", type=float, default=2.0)
    s.add_argument("--memory")
    s.add_argument("--service")
    s.add_argument("--tags")
    s.add_argument("--dry-run", action="store_true")
    s.set_defaults(run=submit)
    t = sub.add_parser("state")
    t.add_argument("--tag", required=True)
    t.set_defaults(run=state)
    args = parser.parse_args()
    args.run(args)


if __name__ == "__main__":
    main()
