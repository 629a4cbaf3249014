from pipeline.simulate.core import main

main()
