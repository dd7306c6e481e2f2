"""The cost model: what each stage of a profile costs in core-hours and wall-clock, from units measured on the
machine (`measure`), the schedule that turns them into a prediction (`model`), the machine's speed read beside
a run (`speed`), and the ``cost`` and ``speed`` commands (`commands`). It reads the pipeline's profiles and
builds its runs to time them; nothing in the pipeline imports it."""
