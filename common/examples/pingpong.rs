use iceoryx2::prelude::*;
fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut cfg = Config::global_config().clone();
    if std::env::args().nth(1).as_deref() == Some("prefix") {
        cfg.global.prefix = FileName::new(b"qp1_00ab_")?;
    }
    let node = NodeBuilder::new().name(&"quadpipe-test".try_into()?).config(&cfg).create::<ipc::Service>()?;
    let svc = node.service_builder(&"quadpipe/v1/00ab/tick".try_into()?).publish_subscribe::<u64>().open_or_create()?;
    let ev = node.service_builder(&"quadpipe/v1/00ab/tick.ev".try_into()?).event().open_or_create()?;
    let p = svc.publisher_builder().create()?;
    let s = svc.subscriber_builder().create()?;
    let n = ev.notifier_builder().create()?;
    let l = ev.listener_builder().create()?;
    p.send_copy(5)?; n.notify()?;
    println!("{:?}", s.receive()?.map(|x| *x));
    let _ = l.try_wait(|_| {});
    std::process::Command::new("sh").arg("-c").arg("ls -la /dev/shm; find /tmp/iceoryx2").status()?;
    Ok(())
}
