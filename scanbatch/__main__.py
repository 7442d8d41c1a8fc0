from scanbatch.console import main

main()
