"""The library's public face, module by module (``scanbatch`` itself exports their names): recording.py (reading
recordings as batches), chain.py (chains for batches), run.py (``filter_recording``), output_choice.py (what OUTPUT
will be)."""
