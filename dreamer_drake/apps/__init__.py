"""The `dreamer-drake` subcommands, one module each (registered in dreamer_drake/cli.py):
    add_arguments(parser)  -- declares the subcommand's options on an argparse parser;
    main(args) -> int      -- runs it (raises errors.UsageError for a bad option value)."""
