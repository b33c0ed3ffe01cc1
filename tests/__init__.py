"""The test suite; its folders mirror the packages (slotnet, datagen, train, slerp, benchmarks)."""
