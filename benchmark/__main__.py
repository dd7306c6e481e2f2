from benchmark.pipeline.cli import main

raise SystemExit(main())
