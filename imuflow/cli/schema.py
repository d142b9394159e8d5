"""``imuflow schema [-o FILE]``: the JSON Schema of pipeline files, from the service manifests
(:mod:`imuflow.runtime.pipeline_schema`), for YAML editors."""

from pathlib import Path

from imuflow.errors import UserInputError


def register(sub):
    p = sub.add_parser("schema", help="write the JSON Schema of pipeline files (for editors: "
                                      "completion and checks of services, params and wires)")
    p.add_argument("-o", "--output", metavar="FILE",
                   help="write to FILE (e.g. schemas/pipeline.schema.json) instead of stdout")
    p.set_defaults(func=main)


def main(args):
    from imuflow.runtime.pipeline_schema import schema_text

    text = schema_text()
    if not args.output:
        print(text, end="")
        return 0
    try:
        Path(args.output).write_text(text)
    except OSError as e:
        raise UserInputError(f"cannot write {args.output}: {e.strerror}") from None
    print(f"wrote {args.output}; name it on a pipeline file's first line: "
          f"# yaml-language-server: $schema=<path to {Path(args.output).name}>")
    return 0
