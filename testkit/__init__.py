"""Test and benchmark tools (fuzzer, impairment relay): not shipped in the wheel."""
